"""Central-difference (leap-frog) update with fixed nodes, rigid reference points and loads.

Velocities live at half steps:
``v_{n+1/2} = ((1 - c dt/2) v_{n-1/2} + dt F_n / m + c dt vref) / (1 + c dt/2)``
(mass-proportional damping c, trapezoidal so that the damping force is ``-c m (vbar_n - vref)``;
``vref`` is 0 for plain mass damping, or a per-node low-pass filtered velocity
``vref <- vref + alpha (v - vref)`` (time constant dt / alpha) so that the damping removes
vibrations but does not drag on slow, steady motion such as a driven quasi-static stretch),
``x_{n+1} = x_n + dt v_{n+1/2}``. Rotations: spatial angular velocity with an isotropic
lumped rotary inertia (no gyroscopic term), ``q_{n+1} = exp(dt w_{n+1/2}) q_n``.

Energy bookkeeping (exact for linear systems at constant dt): the kinetic energy at step n
is ``1/2 m v_{n-1/2} . v_{n+1/2}``; the work of a force F_n is accumulated as
``dt F_n . vbar_n`` and reported minus the tail ``dt/2 F_n . v_{n+1/2}``.

``acc`` holds: 0 external work (accumulated), 1 its tail, 2 damping (accumulated), 3 its
tail, 4 kinetic energy of the last step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .beam import BLOCK, FASTMATH, _beam_forces_add, _beam_forces_add_range, _beam_forces_par, _gather_par

FIX_T = 1
FIX_R = 2
FIX_RP = 4


@njit(cache=True)
def _amplitude(kind, T, tr, t):
    """Scalar amplitude a(t): 0 none (1), 1 quintic smoothstep, 2 constant rate with smooth start."""
    if kind == 0:
        return 1.0
    if t <= 0.0:
        return 0.0
    if kind == 1:
        s = t / T
        if s >= 1.0:
            return 1.0
        return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
    if kind == 2:
        tt = min(t, T)
        # velocity 3 s^2 - 2 s^3 (s = t/tr) up to tr, then 1; displacement normalised at T
        total = T - 0.5 * tr
        if tt < tr:
            s = tt / tr
            u = tr * (s * s * s - 0.5 * s * s * s * s)
        else:
            u = 0.5 * tr + (tt - tr)
        return u / total
    return 1.0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _qexp_mul(wx, wy, wz, h, q, i):
    """q[i] <- exp(h * w) * q[i] (unit quaternion), renormalised."""
    ang = math.sqrt(wx * wx + wy * wy + wz * wz) * h
    ha = 0.5 * ang
    if ha < 0.02:
        # series of cos(ha) and sin(ha) / ha (truncation < 1e-20: round-off); the rotation
        # increment of a stable step is nearly always this small, so no cos/sin calls
        h2 = ha * ha
        c = 1.0 - 0.5 * h2 * (1.0 - h2 * (1.0 / 12.0) * (1.0 - h2 * (1.0 / 30.0) * (1.0 - h2 * (1.0 / 56.0))))
        sf = 0.5 * h * (1.0 - h2 * (1.0 / 6.0) * (1.0 - h2 * 0.05 * (1.0 - h2 * (1.0 / 42.0) * (1.0 - h2 * (1.0 / 72.0)))))
    else:
        c = math.cos(ha)
        sf = math.sin(ha) / ang * h
    dx, dy, dz = sf * wx, sf * wy, sf * wz
    qw, qx, qy, qz = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
    nw = c * qw - (dx * qx + dy * qy + dz * qz)
    nx = c * qx + qw * dx + (dy * qz - dz * qy)
    ny = c * qy + qw * dy + (dz * qx - dx * qz)
    nz = c * qz + qw * dz + (dx * qy - dy * qx)
    # renormalise with one Newton step of 1/sqrt at |q|^2 = 1 (both factors are unit to
    # round-off, so the residual is O(eps^2); no sqrt or division)
    n = 1.5 - 0.5 * (nw * nw + nx * nx + ny * ny + nz * nz)
    q[i, 0] = nw * n
    q[i, 1] = nx * n
    q[i, 2] = ny * n
    q[i, 3] = nz * n


@njit(cache=True)
def _add_loads(t, f, m, ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val):
    """Add the nodal loads at time t to f, m."""
    for k in range(ld_node.shape[0]):
        j = ld_amp[k]
        if amp_kind[j] == 3:
            a = amp_val[j]
        else:
            a = _amplitude(amp_kind[j], amp_T[j], amp_tr[j], t)
        i = ld_node[k]
        for d in range(3):
            f[i, d] += a * ld_F[k, d]
            m[i, d] += a * ld_M[k, d]


@njit(cache=True)
def _compute_forces_ser(t, x, q, el, C, fe, me, nloc, mloc, ue, ptr, idx, f, m, G, O,
                    ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val):
    """Internal (elastic) forces plus nodal loads at time t into f, m (overwritten); fe, me unused,
    G, O: scratch (11 * BLOCK), (16 * BLOCK)."""
    _beam_forces_add(x, q, el, C, nloc, mloc, ue, f, m, G, O)
    _add_loads(t, f, m, ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val)

@njit(cache=True)
def _compute_forces_par(t, x, q, el, C, fe, me, nloc, mloc, ue, ptr, idx, f, m, G, O,
                    ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val):
    """Parallel: internal (elastic) forces plus nodal loads at time t into f, m (overwritten); G, O unused."""
    _beam_forces_par(x, q, el, C, fe, me, nloc, mloc, ue)
    _gather_par(ptr, idx, fe, me, f, m)
    _add_loads(t, f, m, ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val)

@njit(cache=True, parallel=True)
def _advance_nodes_par(dtv, dtx, damp, alpha, vref, wref, x, v, q, w, f, m, mass, jrot, imass, ijrot, fix, acc):
    """Parallel version of :func:`_advance_nodes`."""
    n = x.shape[0]
    nch = 64
    size = (n + nch - 1) // nch
    ke = 0.0
    dd = 0.0
    dtail = 0.0
    for c in prange(nch):
        i0 = c * size
        i1 = min(n, i0 + size)
        if i0 < i1:
            a, b, cc = _advance_range(i0, i1, dtv, dtx, damp, alpha, vref, wref, x, v, q, w, f, m, mass, jrot,
                                      imass, ijrot, fix)
            ke += a
            dd += b
            dtail += cc
    acc[2] += dd
    acc[3] = dtail
    acc[4] = ke


@njit(cache=True)
def _advance_nodes(dtv, dtx, damp, alpha, vref, wref, x, v, q, w, f, m, mass, jrot, imass, ijrot, fix, acc):
    """Leap-frog update of the nodes not driven by reference points; energy increments into acc."""
    ke, dd, dtail = _advance_range(0, x.shape[0], dtv, dtx, damp, alpha, vref, wref, x, v, q, w, f, m, mass, jrot,
                                   imass, ijrot, fix)
    acc[2] += dd
    acc[3] = dtail
    acc[4] = ke


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _advance_range(i0, i1, dtv, dtx, damp, alpha, vref, wref, x, v, q, w, f, m, mass, jrot, imass, ijrot, fix):
    c1 = 1.0 - 0.5 * damp * dtv
    c2 = 1.0 / (1.0 + 0.5 * damp * dtv)
    ke = 0.0
    dd = 0.0
    dtail = 0.0
    filt = alpha != 0.0  # alpha = 0: vref stays as it is (no store)
    dh = damp * dtv
    for i in range(i0, i1):
        fl = fix[i]
        if fl & 4:
            continue
        mi = mass[i]
        ji = jrot[i]
        if fl & 1:
            for d in range(3):
                v[i, d] = 0.0
        else:
            im = dtv * imass[i]
            k = 0.0
            s1 = 0.0
            s2 = 0.0
            for d in range(3):
                vo = v[i, d]
                vr = vref[i, d]
                vn = (c1 * vo + im * f[i, d] + dh * vr) * c2
                vb = 0.5 * (vo + vn)
                k += vo * vn
                s1 += (vb - vr) * vb
                s2 += (vb - vr) * vn
                if filt:
                    vref[i, d] = vr + alpha * (vn - vr)
                v[i, d] = vn
                x[i, d] += dtx * vn
            ke += 0.5 * mi * k
            dd += dh * mi * s1
            dtail += 0.5 * dh * mi * s2
        if fl & 2:
            for d in range(3):
                w[i, d] = 0.0
        else:
            ij = dtv * ijrot[i]
            k = 0.0
            s1 = 0.0
            s2 = 0.0
            for d in range(3):
                wo = w[i, d]
                wr = wref[i, d]
                wn = (c1 * wo + ij * m[i, d] + dh * wr) * c2
                wb = 0.5 * (wo + wn)
                k += wo * wn
                s1 += (wb - wr) * wb
                s2 += (wb - wr) * wn
                if filt:
                    wref[i, d] = wr + alpha * (wn - wr)
                w[i, d] = wn
            ke += 0.5 * ji * k
            dd += dh * ji * s1
            dtail += 0.5 * dh * ji * s2
            _qexp_mul(w[i, 0], w[i, 1], w[i, 2], dtx, q, i)
    return ke, dd, dtail


@njit(cache=True)
def _advance_rps(t, dtv, dtx, x, v, q, w, f, m, mass, jrot, rp_ptr, rp_nodes, rp_r0, rp_c0, rp_vec,
                 rp_amp, rp_free, rp_c, rp_V, rp_q, rp_W, rp_react, rp_pyoff, amp_kind, amp_T, amp_tr, acc):
    """Rigid reference-point sets: prescribed translation, restricted or free rotation.

    t is the time of the force evaluation (step n); the point moves to its target at t + dtx.
    Reactions (force, moment about the point) are written to rp_react (K, 6).
    """
    if rp_ptr.shape[0] <= 1:
        return
    R = np.empty((3, 3))
    Irb = np.empty((3, 3))
    wtail = 0.0
    wacc = 0.0
    ke = 0.0
    for k in range(rp_ptr.shape[0] - 1):
        p0 = rp_ptr[k]
        p1 = rp_ptr[k + 1]
        F = np.zeros(3)
        Mt = np.zeros(3)
        Mk = 0.0
        for p in range(p0, p1):
            i = rp_nodes[p]
            rx = x[i, 0] - rp_c[k, 0]
            ry = x[i, 1] - rp_c[k, 1]
            rz = x[i, 2] - rp_c[k, 2]
            F[0] += f[i, 0]
            F[1] += f[i, 1]
            F[2] += f[i, 2]
            Mt[0] += ry * f[i, 2] - rz * f[i, 1] + m[i, 0]
            Mt[1] += rz * f[i, 0] - rx * f[i, 2] + m[i, 1]
            Mt[2] += rx * f[i, 1] - ry * f[i, 0] + m[i, 2]
            Mk += mass[i]
        j = rp_amp[k]
        if amp_kind[j] == 3:
            a = 1.0
            off = rp_pyoff[k]
        else:
            a = _amplitude(amp_kind[j], amp_T[j], amp_tr[j], t + dtx)
            off = rp_vec[k]
        Vn = np.empty(3)
        for d in range(3):
            cn = rp_c0[k, d] + a * off[d]
            Vn[d] = (cn - rp_c[k, d]) / dtx
        Vo = rp_V[k].copy()
        for d in range(3):
            rp_react[k, d] = Mk * (Vn[d] - Vo[d]) / dtv - F[d]
            wacc += dtv * rp_react[k, d] * 0.5 * (Vo[d] + Vn[d])
            wtail += 0.5 * dtv * rp_react[k, d] * Vn[d]
            ke += 0.5 * Mk * Vo[d] * Vn[d]
        if rp_free[k]:
            Wo = rp_W[k].copy()
            for r in range(3):
                for s in range(3):
                    Irb[r, s] = 0.0
            for p in range(p0, p1):
                i = rp_nodes[p]
                rx = x[i, 0] - rp_c[k, 0]
                ry = x[i, 1] - rp_c[k, 1]
                rz = x[i, 2] - rp_c[k, 2]
                mi = mass[i]
                r2 = rx * rx + ry * ry + rz * rz
                Irb[0, 0] += mi * (r2 - rx * rx) + jrot[i]
                Irb[1, 1] += mi * (r2 - ry * ry) + jrot[i]
                Irb[2, 2] += mi * (r2 - rz * rz) + jrot[i]
                Irb[0, 1] -= mi * rx * ry
                Irb[0, 2] -= mi * rx * rz
                Irb[1, 2] -= mi * ry * rz
            Irb[1, 0] = Irb[0, 1]
            Irb[2, 0] = Irb[0, 2]
            Irb[2, 1] = Irb[1, 2]
            L = Irb @ Wo + dtv * Mt
            Wn = np.linalg.solve(Irb, L)
            for d in range(3):
                ke += 0.5 * Wo[d] * (Irb[d, 0] * Wn[0] + Irb[d, 1] * Wn[1] + Irb[d, 2] * Wn[2])
                rp_react[k, 3 + d] = 0.0
            _qexp_mul(Wn[0], Wn[1], Wn[2], dtx, rp_q, k)
            rp_W[k] = Wn
        else:
            for d in range(3):
                rp_react[k, 3 + d] = -Mt[d]
        qw, qx, qy, qz = rp_q[k, 0], rp_q[k, 1], rp_q[k, 2], rp_q[k, 3]
        R[0, 0] = 1 - 2 * (qy * qy + qz * qz)
        R[0, 1] = 2 * (qx * qy - qw * qz)
        R[0, 2] = 2 * (qx * qz + qw * qy)
        R[1, 0] = 2 * (qx * qy + qw * qz)
        R[1, 1] = 1 - 2 * (qx * qx + qz * qz)
        R[1, 2] = 2 * (qy * qz - qw * qx)
        R[2, 0] = 2 * (qx * qz - qw * qy)
        R[2, 1] = 2 * (qy * qz + qw * qx)
        R[2, 2] = 1 - 2 * (qx * qx + qy * qy)
        for d in range(3):
            rp_c[k, d] += dtx * Vn[d]
        rp_V[k] = Vn
        for p in range(p0, p1):
            i = rp_nodes[p]
            for d in range(3):
                xn = rp_c[k, d] + R[d, 0] * rp_r0[p, 0] + R[d, 1] * rp_r0[p, 1] + R[d, 2] * rp_r0[p, 2]
                v[i, d] = (xn - x[i, d]) / dtx
                x[i, d] = xn
                w[i, d] = rp_W[k, d] if rp_free[k] else 0.0
            for d in range(4):
                q[i, d] = rp_q[k, d]
    acc[0] += wacc
    acc[1] += wtail
    acc[4] += ke


@njit(cache=True)
def _save_load_velocities(ld_node, v, w, vprev, wprev):
    """Velocities of the loaded nodes before the update (for :func:`_load_work`)."""
    for k in range(ld_node.shape[0]):
        i = ld_node[k]
        for d in range(3):
            vprev[i, d] = v[i, d]
            wprev[i, d] = w[i, d]


@njit(cache=True)
def _load_work(t, dtv, v, w, vprev, wprev, ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val, acc):
    """Work of the nodal loads over the last step into acc[0], tail into acc[1]."""
    wa = 0.0
    wt = 0.0
    for k in range(ld_node.shape[0]):
        j = ld_amp[k]
        if amp_kind[j] == 3:
            a = amp_val[j]
        else:
            a = _amplitude(amp_kind[j], amp_T[j], amp_tr[j], t)
        i = ld_node[k]
        for d in range(3):
            Fd = a * ld_F[k, d]
            Md = a * ld_M[k, d]
            wa += dtv * (Fd * 0.5 * (vprev[i, d] + v[i, d]) + Md * 0.5 * (wprev[i, d] + w[i, d]))
            wt += 0.5 * dtv * (Fd * v[i, d] + Md * w[i, d])
    acc[0] += wa
    acc[1] += wt


@njit(cache=True)
def _run_steps_ser(nsteps, t, dt, dtv0, damp, alpha, vref, wref, x, v, q, w, mass, jrot, imass, ijrot, fix, vprev,
                   wprev, f, m,
               el, C, fe, me, nloc, mloc, ue, ptr, idx, G, O,
               ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val,
               rp_ptr, rp_nodes, rp_r0, rp_c0, rp_vec, rp_amp, rp_free, rp_c, rp_V, rp_q, rp_W, rp_react,
               rp_pyoff, acc, t_stop):
    """Run up to nsteps full steps (no Python force providers); stop once t >= t_stop.

    Returns the number of steps taken. The first step uses dtv0 for the velocity update
    (after a time-step change). Stops early if a non-finite value appears.
    """
    n_done = 0
    dtv = dtv0
    for s in range(nsteps):
        if t >= t_stop:
            break
        _compute_forces_ser(t, x, q, el, C, fe, me, nloc, mloc, ue, ptr, idx, f, m, G, O,
                        ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val)
        acc[1] = 0.0
        _save_load_velocities(ld_node, v, w, vprev, wprev)
        _advance_nodes(dtv, dt, damp, alpha, vref, wref, x, v, q, w, f, m, mass, jrot, imass, ijrot, fix, acc)
        _advance_rps(t, dtv, dt, x, v, q, w, f, m, mass, jrot, rp_ptr, rp_nodes, rp_r0, rp_c0, rp_vec,
                     rp_amp, rp_free, rp_c, rp_V, rp_q, rp_W, rp_react, rp_pyoff, amp_kind, amp_T, amp_tr, acc)
        _load_work(t, dtv, v, w, vprev, wprev, ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr,
                   amp_val, acc)
        t += dt
        dtv = dt
        n_done += 1
        if not math.isfinite(acc[4]):
            break
    return n_done


@njit(cache=True)
def _run_steps_par(nsteps, t, dt, dtv0, damp, alpha, vref, wref, x, v, q, w, mass, jrot, imass, ijrot, fix, vprev,
                   wprev, f, m,
               el, C, fe, me, nloc, mloc, ue, ptr, idx, G, O,
               ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val,
               rp_ptr, rp_nodes, rp_r0, rp_c0, rp_vec, rp_amp, rp_free, rp_c, rp_V, rp_q, rp_W, rp_react,
               rp_pyoff, acc, t_stop):
    """Parallel version of :func:`_run_steps_ser`: run up to nsteps full steps (no Python force providers); stop once t >= t_stop.

    Returns the number of steps taken. The first step uses dtv0 for the velocity update
    (after a time-step change). Stops early if a non-finite value appears.
    """
    n_done = 0
    dtv = dtv0
    for s in range(nsteps):
        if t >= t_stop:
            break
        _compute_forces_par(t, x, q, el, C, fe, me, nloc, mloc, ue, ptr, idx, f, m, G, O,
                        ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val)
        acc[1] = 0.0
        _save_load_velocities(ld_node, v, w, vprev, wprev)
        _advance_nodes_par(dtv, dt, damp, alpha, vref, wref, x, v, q, w, f, m, mass, jrot, imass, ijrot, fix, acc)
        _advance_rps(t, dtv, dt, x, v, q, w, f, m, mass, jrot, rp_ptr, rp_nodes, rp_r0, rp_c0, rp_vec,
                     rp_amp, rp_free, rp_c, rp_V, rp_q, rp_W, rp_react, rp_pyoff, amp_kind, amp_T, amp_tr, acc)
        _load_work(t, dtv, v, w, vprev, wprev, ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr,
                   amp_val, acc)
        t += dt
        dtv = dt
        n_done += 1
        if not math.isfinite(acc[4]):
            break
    return n_done


@njit(cache=True, parallel=True)
def _run_steps_parts(nsteps, t, dt, dtv0, damp, alpha, vref, wref, x, v, q, w, mass, jrot, imass, ijrot, fix, vprev,
                     wprev, f, m,
                     el, C, nloc, mloc, ue, ld_node, ld_F, ld_M, ld_amp, amp_kind, amp_T, amp_tr, amp_val,
                     part_e, part_n, part_ld, acc, t_stop):
    """Independent parts over threads, each for all the steps (one thread barrier per call).

    Part k owns the elements part_e[k]..part_e[k+1]-1, the nodes part_n[k]..part_n[k+1]-1
    and the loads part_ld[k]..part_ld[k+1]-1 (loads sorted by node); no element or load of
    one part touches another part's nodes, and there are no reference points. Same steps,
    arithmetic and energy bookkeeping as :func:`_run_steps_ser` (energy sums in another
    order), but no early stop on non-finite values (the caller's checks catch them).
    Returns the number of steps taken.
    """
    n_do = 0
    tt = t
    for s in range(nsteps):
        if tt >= t_stop:
            break
        tt += dt
        n_do += 1
    nparts = part_e.shape[0] - 1
    wext = 0.0
    wtail = 0.0
    dsum = 0.0
    dtail = 0.0
    ke = 0.0
    for k in prange(nparts):
        e0, e1 = part_e[k], part_e[k + 1]
        n0, n1 = part_n[k], part_n[k + 1]
        l0, l1 = part_ld[k], part_ld[k + 1]
        G = np.empty(11 * BLOCK)
        O = np.empty(16 * BLOCK)
        a = np.zeros(5)
        tk = t
        dtv = dtv0
        for s in range(n_do):
            _beam_forces_add_range(e0, e1, n0, n1, x, q, el, C, nloc, mloc, ue, f, m, G, O)
            _add_loads(tk, f, m, ld_node[l0:l1], ld_F[l0:l1], ld_M[l0:l1], ld_amp[l0:l1], amp_kind, amp_T, amp_tr,
                       amp_val)
            a[1] = 0.0
            _save_load_velocities(ld_node[l0:l1], v, w, vprev, wprev)
            kk, dd, dt_ = _advance_range(n0, n1, dtv, dt, damp, alpha, vref, wref, x, v, q, w, f, m, mass, jrot,
                                         imass, ijrot, fix)
            a[2] += dd
            a[3] = dt_
            a[4] = kk
            _load_work(tk, dtv, v, w, vprev, wprev, ld_node[l0:l1], ld_F[l0:l1], ld_M[l0:l1], ld_amp[l0:l1], amp_kind,
                       amp_T, amp_tr, amp_val, a)
            tk += dt
            dtv = dt
        wext += a[0]
        wtail += a[1]
        dsum += a[2]
        dtail += a[3]
        ke += a[4]
    if n_do > 0:
        acc[0] += wext
        acc[1] = wtail
        acc[2] += dsum
        acc[3] = dtail
        acc[4] = ke
    return n_do
