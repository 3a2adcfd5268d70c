"""Geometrically exact two-node beam element kernels (Simo–Reissner rod, one-point rule).

Kinematics: every node carries a position ``x`` and a rotation ``q`` (unit quaternion
``(w, x, y, z)``, spatial, identity in the reference configuration). Element e
(nodes a, b; reference length L0; reference frame ``lam0[e]`` whose third column is the
reference tangent) has the relative rotation ``phi = log(R_a^T R_b)``, the midpoint frame
``Lam = R_a exp(phi / 2) lam0`` and the strains (in ``Lam`` coordinates)

    gamma = Lam^T (x_b - x_a) / L0 - e3      (shear 1, 2; axial 3)
    kappa = lam0^T phi / L0                  (bending 1, 2; twist 3)

with the energy ``U = L0 / 2 (gamma . Cg gamma + kappa . Ck kappa)``, ``Cg = (kGA, kGA, EA)``,
``Ck = (EI, EI, GJ)``. The nodal forces and moments are the exact derivatives of U (the
variations of the midpoint frame and of ``phi`` use the SO(3) left Jacobian), so the
explicit integration conserves energy to O(dt^2) and the energy balance is a real check.
Cost: about 400 flops per element and step, O(E); parallel over elements (prange), the
element end forces are gathered per node through a node-to-element CSR table (no atomics).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# Fast-math flags that only change round-off (FMA contraction, reassociation, reciprocal
# multiplication, signed zeros). NaN/inf semantics are kept ('nnan'/'ninf' are NOT set),
# so the non-finite checks of the integrator stay valid.
FASTMATH = {"contract", "arcp", "nsz", "reassoc"}


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _jl_coeffs(t, c, s):
    """alpha1 = (1 - cos t)/t^2, alpha2 = (t - sin t)/t^3 of the SO(3) left Jacobian.

    ``c = cos t``, ``s = sin t`` are given (the half-angle quaternion of the element holds
    them), so no trigonometric calls; 1 - cos t = s^2 / (1 + c) has no cancellation. Below
    t = 0.05 the series (to t^8: truncation < 1e-21) avoids the cancellation in t - sin t.
    """
    t2 = t * t
    if t < 0.05:
        a1 = 0.5 - t2 * (1.0 / 24.0 - t2 * (1.0 / 720.0 - t2 * (1.0 / 40320.0 - t2 * (1.0 / 3628800.0))))
        a2 = 1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5040.0 - t2 * (1.0 / 362880.0 - t2 * (1.0 / 39916800.0))))
        return a1, a2
    return s * s / ((1.0 + c) * t2), (t - s) / (t2 * t)


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _jlinv_beta(th, ch, sh):
    """beta = 1/th^2 - (1 + cos th)/(2 th sin th) of the inverse left Jacobian.

    ``ch = cos(th/2)``, ``sh = sin(th/2)`` are given: (1 + cos th)/(2 th sin th) =
    ch / (2 th sh), no trigonometric calls. Below th = 0.1 the series (to th^8: truncation
    < 1e-20) avoids the cancellation.
    """
    t2 = th * th
    if th < 0.1:
        return 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 * (1.0 / 1209600.0 + t2 * (1.0 / 47900160.0))))
    return (1.0 / th - 0.5 * ch / sh) / th


@njit(cache=True, parallel=True)
def _beam_forces_par(x, q, el, L0, lam0, cg, ck, fe, me, nloc, mloc, ue):
    """Parallel version of :func:`_beam_forces` (chunks of elements over threads)."""
    ne = el.shape[0]
    nch = 64
    size = (ne + nch - 1) // nch
    for c in prange(nch):
        e0 = c * size
        e1 = min(ne, e0 + size)
        if e0 < e1:
            _beam_forces_range(e0, e1, x, q, el, L0, lam0, cg, ck, fe, me, nloc, mloc, ue)


@njit(cache=True)
def _beam_forces(x, q, el, L0, lam0, cg, ck, fe, me, nloc, mloc, ue):
    """Element end forces/moments (E, 2, 3), local resultants (E, 3) and energies (E,) (serial)."""
    _beam_forces_range(0, el.shape[0], x, q, el, L0, lam0, cg, ck, fe, me, nloc, mloc, ue)


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _rotmat9(w, x, y, z):
    """Rotation matrix of the unit quaternion (w, x, y, z) as 9 scalars, row-major."""
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _half_angle_factor(s, rw):
    """th = 2 atan2(s, rw) and fac = th / s for rw >= 0 (fac = 2 / rw at s = 0).

    Small angles (s < 0.01 rw) use the series of atan(z) / z to z^8 (truncation below
    1e-17 relative, i.e. round-off), which avoids the atan2 call on nearly every element.
    """
    if s < 0.01 * rw:
        ir = 1.0 / rw
        z = s * ir
        z2 = z * z
        fac = 2.0 * ir * (1.0 - z2 * (1.0 / 3.0 - z2 * (0.2 - z2 * (1.0 / 7.0 - z2 * (1.0 / 9.0)))))
        return fac * s, fac
    th = 2.0 * math.atan2(s, rw)
    return th, th / s


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _beam_forces_range(e0, e1, x, q, el, L0, lam0, cg, ck, fe, me, nloc, mloc, ue):
    """Element end forces/moments of elements e0..e1-1 into fe, me (E, 2, 3)."""
    for e in range(e0, e1):
        Nx, Ny, Nz, max_, may, maz, mbx, mby, mbz = _beam_element(e, el[e, 0], el[e, 1], x, q, L0, lam0, cg, ck,
                                                                  nloc, mloc, ue)
        fe[e, 0, 0] = Nx
        fe[e, 0, 1] = Ny
        fe[e, 0, 2] = Nz
        fe[e, 1, 0] = -Nx
        fe[e, 1, 1] = -Ny
        fe[e, 1, 2] = -Nz
        me[e, 0, 0] = max_
        me[e, 0, 1] = may
        me[e, 0, 2] = maz
        me[e, 1, 0] = mbx
        me[e, 1, 1] = mby
        me[e, 1, 2] = mbz


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _beam_forces_add(x, q, el, L0, lam0, cg, ck, nloc, mloc, ue, f, m):
    """Serial: nodal forces and moments of all elements into f, m (N, 3) (overwritten), without
    the per-element end arrays and the node gather of :func:`_beam_forces` + :func:`_gather`."""
    f[:] = 0.0
    m[:] = 0.0
    for e in range(el.shape[0]):
        a = el[e, 0]
        b = el[e, 1]
        Nx, Ny, Nz, max_, may, maz, mbx, mby, mbz = _beam_element(e, a, b, x, q, L0, lam0, cg, ck, nloc, mloc, ue)
        f[a, 0] += Nx
        f[a, 1] += Ny
        f[a, 2] += Nz
        f[b, 0] -= Nx
        f[b, 1] -= Ny
        f[b, 2] -= Nz
        m[a, 0] += max_
        m[a, 1] += may
        m[a, 2] += maz
        m[b, 0] += mbx
        m[b, 1] += mby
        m[b, 2] += mbz


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _beam_element(e, a, b, x, q, L0, lam0, cg, ck, nloc, mloc, ue):
    """One element (nodes a, b): writes nloc[e], mloc[e], ue[e]; returns the force on node a
    (node b gets its negative), the moment on a and the moment on b (9 scalars; all
    intermediate matrices in scalars)."""
    aw, ax, ay, az = q[a, 0], q[a, 1], q[a, 2], q[a, 3]
    bw, bx, by, bz = q[b, 0], q[b, 1], q[b, 2], q[b, 3]
    # relative rotation qr = conj(qa) * qb (in a's material coordinates)
    rw = aw * bw + ax * bx + ay * by + az * bz
    rx = aw * bx - bw * ax - (ay * bz - az * by)
    ry = aw * by - bw * ay - (az * bx - ax * bz)
    rz = aw * bz - bw * az - (ax * by - ay * bx)
    if rw < 0.0:
        rw, rx, ry, rz = -rw, -rx, -ry, -rz
    s = math.sqrt(rx * rx + ry * ry + rz * rz)
    th, fac = _half_angle_factor(s, rw)
    px, py, pz = fac * rx, fac * ry, fac * rz  # phi
    # half rotation sqrt(qr) = normalize(1 + qr), midpoint qm = qa * qh
    hw = 1.0 + rw
    hn = 1.0 / math.sqrt(hw * hw + s * s)
    hw *= hn
    hx, hy, hz = rx * hn, ry * hn, rz * hn
    mw = aw * hw - (ax * hx + ay * hy + az * hz)
    mx = aw * hx + hw * ax + (ay * hz - az * hy)
    my = aw * hy + hw * ay + (az * hx - ax * hz)
    mz = aw * hz + hw * az + (ax * hy - ay * hx)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotmat9(mw, mx, my, mz)
    l00, l01, l02 = lam0[e, 0, 0], lam0[e, 0, 1], lam0[e, 0, 2]
    l10, l11, l12 = lam0[e, 1, 0], lam0[e, 1, 1], lam0[e, 1, 2]
    l20, l21, l22 = lam0[e, 2, 0], lam0[e, 2, 1], lam0[e, 2, 2]
    # Lam = R lam0
    L00 = r00 * l00 + r01 * l10 + r02 * l20
    L01 = r00 * l01 + r01 * l11 + r02 * l21
    L02 = r00 * l02 + r01 * l12 + r02 * l22
    L10 = r10 * l00 + r11 * l10 + r12 * l20
    L11 = r10 * l01 + r11 * l11 + r12 * l21
    L12 = r10 * l02 + r11 * l12 + r12 * l22
    L20 = r20 * l00 + r21 * l10 + r22 * l20
    L21 = r20 * l01 + r21 * l11 + r22 * l21
    L22 = r20 * l02 + r21 * l12 + r22 * l22
    dx = x[b, 0] - x[a, 0]
    dy = x[b, 1] - x[a, 1]
    dz = x[b, 2] - x[a, 2]
    Le = L0[e]
    il = 1.0 / Le
    g0 = (L00 * dx + L10 * dy + L20 * dz) * il
    g1 = (L01 * dx + L11 * dy + L21 * dz) * il
    g2 = (L02 * dx + L12 * dy + L22 * dz) * il - 1.0
    k0 = (l00 * px + l10 * py + l20 * pz) * il
    k1 = (l01 * px + l11 * py + l21 * pz) * il
    k2 = (l02 * px + l12 * py + l22 * pz) * il
    n0 = cg[e, 0] * g0
    n1 = cg[e, 1] * g1
    n2 = cg[e, 2] * g2
    m0 = ck[e, 0] * k0
    m1 = ck[e, 1] * k1
    m2 = ck[e, 2] * k2
    nloc[e, 0] = n0
    nloc[e, 1] = n1
    nloc[e, 2] = n2
    mloc[e, 0] = m0
    mloc[e, 1] = m1
    mloc[e, 2] = m2
    ue[e] = 0.5 * Le * (n0 * g0 + n1 * g1 + n2 * g2 + m0 * k0 + m1 * k1 + m2 * k2)
    # spatial force N = Lam n
    Nx = L00 * n0 + L01 * n1 + L02 * n2
    Ny = L10 * n0 + L11 * n1 + L12 * n2
    Nz = L20 * n0 + L21 * n1 + L22 * n2
    # g = N x d: derivative of U wrt the midpoint rotation
    gx = Ny * dz - Nz * dy
    gy = Nz * dx - Nx * dz
    gz = Nx * dy - Ny * dx
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = _rotmat9(aw, ax, ay, az)
    yx = a00 * gx + a10 * gy + a20 * gz
    yy = a01 * gx + a11 * gy + a21 * gz
    yz = a02 * gx + a12 * gy + a22 * gz
    # y1 = J_l(phi/2)^T y = y - a1 (h x y) + a2 h x (h x y), h = phi / 2
    c1, c2 = _jl_coeffs(0.5 * th, rw, s)  # (rw, s) = (cos, sin) of th / 2
    hx2, hy2, hz2 = 0.5 * px, 0.5 * py, 0.5 * pz
    cx = hy2 * yz - hz2 * yy
    cy = hz2 * yx - hx2 * yz
    cz = hx2 * yy - hy2 * yx
    ccx = hy2 * cz - hz2 * cy
    ccy = hz2 * cx - hx2 * cz
    ccz = hx2 * cy - hy2 * cx
    y1x = yx - c1 * cx + c2 * ccx
    y1y = yy - c1 * cy + c2 * ccy
    y1z = yz - c1 * cz + c2 * ccz
    # the bending part z = lam0 mloc also needs J_l^{-T}(phi); then rotate by R_a
    beta = _jlinv_beta(th, rw, s)
    zx = l00 * m0 + l01 * m1 + l02 * m2
    zy = l10 * m0 + l11 * m1 + l12 * m2
    zz = l20 * m0 + l21 * m1 + l22 * m2
    # part 0: A^T g = 0.5 * R_a J^{-T} J_h^T R_a^T g
    cx = py * y1z - pz * y1y
    cy = pz * y1x - px * y1z
    cz = px * y1y - py * y1x
    ccx = py * cz - pz * cy
    ccy = pz * cx - px * cz
    ccz = px * cy - py * cx
    vx = y1x + 0.5 * cx + beta * ccx
    vy = y1y + 0.5 * cy + beta * ccy
    vz = y1z + 0.5 * cz + beta * ccz
    atx = 0.5 * (a00 * vx + a01 * vy + a02 * vz)
    aty = 0.5 * (a10 * vx + a11 * vy + a12 * vz)
    atz = 0.5 * (a20 * vx + a21 * vy + a22 * vz)
    # part 1: R_a J^{-T}(phi) z
    cx = py * zz - pz * zy
    cy = pz * zx - px * zz
    cz = px * zy - py * zx
    ccx = py * cz - pz * cy
    ccy = pz * cx - px * cz
    ccz = px * cy - py * cx
    vx = zx + 0.5 * cx + beta * ccx
    vy = zy + 0.5 * cy + beta * ccy
    vz = zz + 0.5 * cz + beta * ccz
    sx = a00 * vx + a01 * vy + a02 * vz
    sy = a10 * vx + a11 * vy + a12 * vz
    sz = a20 * vx + a21 * vy + a22 * vz
    return (Nx, Ny, Nz, atx - gx + sx, aty - gy + sy, atz - gz + sz,
            -atx - sx, -aty - sy, -atz - sz)


@njit(cache=True, parallel=True)
def _gather_par(ptr, idx, fe, me, f, m):
    """Parallel version of :func:`_gather`."""
    n = f.shape[0]
    nch = 64
    size = (n + nch - 1) // nch
    for c in prange(nch):
        i0 = c * size
        i1 = min(n, i0 + size)
        if i0 < i1:
            _gather_range(i0, i1, ptr, idx, fe, me, f, m)


@njit(cache=True)
def _gather(ptr, idx, fe, me, f, m):
    """f[i] = sum of the element end forces at node i (CSR ptr/idx of e*2+end); same for m."""
    _gather_range(0, f.shape[0], ptr, idx, fe, me, f, m)


@njit(cache=True)
def _gather_range(i0, i1, ptr, idx, fe, me, f, m):
    fe2 = fe.reshape(-1, 3)
    me2 = me.reshape(-1, 3)
    for i in range(i0, i1):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        mx = 0.0
        my = 0.0
        mz = 0.0
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            fx += fe2[j, 0]
            fy += fe2[j, 1]
            fz += fe2[j, 2]
            mx += me2[j, 0]
            my += me2[j, 1]
            mz += me2[j, 2]
        f[i, 0] = fx
        f[i, 1] = fy
        f[i, 2] = fz
        m[i, 0] = mx
        m[i, 1] = my
        m[i, 2] = mz


@njit(cache=True)
def _stable_dt(L0, area, inertia, rho, E, G, kshear, ms, rs, n_axial, out):
    """Element-by-element bound of the stable central-difference step (E,) [s].

    Uses the element's own lumped mass share (m = ms rho A L0 / 2 per node, rotary
    j = rs ms rho 2I L0 / 2) and the exact frequencies of the linear one-point element:
    axial 4E/(ms rho L0^2), torsion and antisymmetric bending 2k/j, coupled
    shear-rotation kGA L0 (2/(L0^2 m) + 1/(2 j)) plus the geometric stiffness of the
    current axial force. The global maximum frequency never exceeds the largest element
    one, so dt = 2 / omega_max is safe (times the user's safety factor).
    """
    for e in range(L0.shape[0]):
        L = L0[e]
        A = area[e]
        I = inertia[e]
        m = ms[e] * rho * A * L * 0.5
        j = rs * ms[e] * rho * I * L
        w_ax = 2.0 * E * A / (L * m)
        w_tor = 2.0 * G * 2.0 * I / (L * j)
        w_bend = 2.0 * E * I / (L * j)
        w_sh = kshear * G * A * L * (2.0 / (L * L * m) + 0.5 / j) + 2.0 * abs(n_axial[e]) / (L * m)
        w2 = max(max(w_ax, w_tor), max(w_bend, w_sh))
        out[e] = 2.0 / math.sqrt(w2)


@njit(cache=True)
def _element_stress(nloc, mloc, radius, out_sigma1):
    """Maximum principal stress at the fibre surface, sigma = N/A + |M| r / I, tau = |T| r / J."""
    for e in range(nloc.shape[0]):
        r = radius[e]
        A = math.pi * r * r
        I = 0.25 * math.pi * r**4
        J = 2.0 * I
        M = math.sqrt(mloc[e, 0] ** 2 + mloc[e, 1] ** 2)
        sig = nloc[e, 2] / A + M * r / I
        tau = abs(mloc[e, 2]) * r / J
        out_sigma1[e] = 0.5 * sig + math.sqrt(0.25 * sig * sig + tau * tau)
