"""Numba kernels for beam-to-beam contact: broad phase, narrow phase, penalty and friction.

All kernels take plain contiguous arrays and scalars and write results into
preallocated arrays; :mod:`solver.contact` owns validation and state.

Cost
----
* ``_build_pairs_gaps`` — the broad phase (Verlet list with the gaps, the skip bounds), in
  :mod:`solver._kernels.contact_broad`: spatial hashing, O(E + P + cells), serial or over threads.
* ``_pair_groups`` — O(P) counting sort of pair ends by element.
* ``_pair_forces`` — O(P) in candidate pairs, serial (``_pair_forces_par``: the same body
  over numba threads, same results; slower than serial on the shared, oversubscribed
  2-core machine). Cheap exits keep most pairs short: a pair whose gap at the build, moved
  by the skin test's affine map and minus its nodes' residual displacements, is positive skips the
  closest points (the bound test in pass 1); a pair found apart (and without overclosure
  ramp work) skips the normal and the node rules. The damping and friction work of the
  previous step's forces is booked per pair (no nodal scatter). The loop bodies call no
  helper taking arrays: numba reference-counts each array argument per call, which cost
  more than the arithmetic (a per-pair helper with ~25 array arguments made the kernel
  ~10x slower; the node rules' helpers take scalars). The scatter to nodes is an
  O(P) loop in a fixed number of parts (pair ranges, a node buffer each; over threads: no atomics,
  deterministic).
* In touching bundles the candidate pairs are genuine: parallel neighbours overlap ~3
  elements of each of ~6 neighbour fibres (P ~ 8 E, ~40 % penetrating, the rest within a
  fraction of a radius; a smaller skin barely removes pairs), so the closest points alone
  cost about one contact-free beam step (twisted 100-fibre bundle: 0.6 ms for 38 600
  pairs against 0.54 ms per beam step).
See ``benchmarks/bench_contact.py`` for measured times per step.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange  # noqa: F401  (prange: serial range in non-parallel kernels)

from ct2fibre._shared._segment_kernels import PARALLEL_SIN2 as _PARALLEL_SIN2
from ct2fibre._shared._segment_kernels import segment_closest_params as _closest_params
from ct2fibre._shared._segment_kernels import segment_contact_point as _contact_point
from ct2fibre._shared._segment_kernels import segment_pair_distance as _segment_pair_distance

from ._twin import parallel_twin
from .contact_broad import _build_pairs, _build_pairs_gaps, _hot_pairs_gaps  # noqa: F401  (the broad phase, re-exported)
from .contact_skin import (  # noqa: F401  (the skin test, re-exported)
    _SKIN_TOL, _affine_skin_test, _axial_map_residuals, _credit_margins, _lsq_map, _map_residuals)


@njit(cache=True)
def _neg2(g):
    """Square of the negative part of g (penetration squared)."""
    return g * g if g < 0.0 else 0.0


@njit(cache=True, inline="always")
def _tangent_spring(ux, uy, uz, nx, ny, nz):
    """A stick-spring vector rotated into the tangent plane of unit normal n, its length kept.

    Returns the new vector and its squared length (friction history of a contact whose normal
    turns; shared by beam-beam and rigid-wall contact).
    """
    un = ux * nx + uy * ny + uz * nz
    old2 = ux * ux + uy * uy + uz * uz
    ux -= un * nx
    uy -= un * ny
    uz -= un * nz
    new2 = ux * ux + uy * uy + uz * uz
    if new2 > 0.0 and old2 > 0.0:
        sc = np.sqrt(old2 / new2)
        ux *= sc
        uy *= sc
        uz *= sc
        new2 = old2
    return ux, uy, uz, new2


@njit(cache=True, inline="always")
def _coulomb(ux, uy, uz, vtx, vty, vtz, kt, ct, cap):
    """Elastic stick spring u (stiffness kt, damping ct) against tangential velocity vt, capped at
    the Coulomb limit ``cap``: friction force, spring after the step (reset to the slip force
    on slip) and whether the contact slips. Shared by beam-beam and rigid-wall contact.
    """
    ftx = -kt * ux - ct * vtx
    fty = -kt * uy - ct * vty
    ftz = -kt * uz - ct * vtz
    ftm = np.sqrt(ftx * ftx + fty * fty + ftz * ftz)
    if ftm > cap:
        sc = cap / ftm if ftm > 0.0 else 0.0
        ftx *= sc
        fty *= sc
        ftz *= sc
        return ftx, fty, ftz, -ftx / kt, -fty / kt, -ftz / kt, True
    return ftx, fty, ftz, ux, uy, uz, False


@njit(cache=True, inline="always")
def _stick_spring_step(ux, uy, uz, nx, ny, nz, vtx, vty, vtz, kt, zeta, meff, cap, friction, dt):
    """One step of a contact's stick spring u under tangential velocity vt (normal n), capped at
    the Coulomb limit ``cap`` (shared by the pair and the node-chain contact).

    Returns the friction force, the spring after the step, whether it slips, the friction work
    of the step's first half minus the change of stored spring energy [J] (the second half is
    booked at the next step, see ``_pair_forces``), and the spring energy now [J]. Without
    ``friction`` everything is 0 (no spring).
    """
    ux, uy, uz, new2 = _tangent_spring(ux, uy, uz, nx, ny, nz)
    if not friction:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, 0.0, 0.0
    e_t_old = 0.5 * kt * new2
    ux += vtx * dt
    uy += vty * dt
    uz += vtz * dt
    ct = 2.0 * zeta * np.sqrt(kt * meff)
    ftx, fty, ftz, ux, uy, uz, sl = _coulomb(ux, uy, uz, vtx, vty, vtz, kt, ct, cap)
    e_t_new = 0.5 * kt * (ux * ux + uy * uy + uz * uz)
    qf = -0.5 * (ftx * vtx + fty * vty + ftz * vtz) * dt - (e_t_new - e_t_old)
    return ftx, fty, ftz, ux, uy, uz, sl, qf, e_t_new


@njit(cache=True, inline="always")
def _damped_normal(f_el, kw, zeta, mi, mj, vn):
    """A contact's normal force from its elastic part ``f_el`` [N] (penalty ``kw`` [N/m]), with
    damping ``zeta`` of critical on the reduced mass of ``mi`` and ``mj`` [kg] at normal velocity
    ``vn`` [m/s], never pulling (shared by the pair and the node-chain contact).

    Returns the reduced mass [kg], the normal force and its damping part [N].
    """
    meff = mi * mj / (mi + mj) if mi + mj > 0.0 else 0.0
    f_d = -2.0 * zeta * np.sqrt(kw * meff) * vn
    fn = f_el + f_d
    if fn < 0.0:  # no adhesion: damping may not pull
        f_d = -f_el
        fn = 0.0
    return meff, fn, f_d


_SNAP = 1e-9  # closest-point parameters this close to an end count as clamped to it
_KINK_ZONE = 0.25  # neighbouring minima with feet this close (parameter) to their shared node merge


@njit(cache=True, inline="always")
def _closer_past_node(px, py, pz, fx, fy, fz, qx, qy, qz):
    """Whether the neighbour element (node p to far node f) comes closer to point q than p.

    Node rule for a contact clamped to node p shared by elements e (lower index) and e'
    (higher index, far node f): one contact at most is kept. e' never keeps a contact
    clamped to p (``drop_end``); e keeps it unless e' comes closer to q, i.e.
    ``(q - p) . (f - p) > SNAP |f - p|^2``. Past that threshold the closest point of e' lies
    at a parameter above ``SNAP`` (the distance is convex along e' with curvature
    <= 2 |f - p|^2), so e' keeps it as an interior contact: the decision never drops both
    and is immune to round-off at symmetric crossings. Scalars only (see ``_pair_forces``).
    """
    ux = fx - px
    uy = fy - py
    uz = fz - pz
    dot = (qx - px) * ux + (qy - py) * uy + (qz - pz) * uz
    return dot > _SNAP * (ux * ux + uy * uy + uz * uz)


@njit(cache=True, inline="always")
def _deeper_past_node(px, py, pz, fx, fy, fz, cx, cy, cz, q0x, q0y, q0z, q1x, q1y, q1z, d, wins_tie):
    """Whether the neighbour element (node p to far node f) has a deeper interior contact with
    segment q0q1 than the distance ``d`` found on this element (partner point c).

    At a concave kink of a polyline the distance to a partner has two interior minima near
    the shared node p, one on each element; only the deeper one is a contact (the smooth
    fibre has one). Checked where the partner point c lies on the neighbour's side of p
    (gate ``cos > -0.05``); ties go to the neighbour if ``wins_tie`` (lower node index).
    Keeping the deeper minimum makes the contact energy continuous when the second minimum
    appears at p (it appears shallower) or the two swap. Only minima whose feet both lie
    within ``_KINK_ZONE`` (parameter) of p are merged (the caller checks this element's
    foot): feet farther apart sample a line contact (a fibre wrapped round its partner,
    feet at the element middles) and both count. Scalars only (see ``_pair_forces``).
    """
    ux = fx - px
    uy = fy - py
    uz = fz - pz
    wx = cx - px
    wy = cy - py
    wz = cz - pz
    dot = wx * ux + wy * uy + wz * uz
    if dot <= -0.05 * np.sqrt((ux * ux + uy * uy + uz * uz) * (wx * wx + wy * wy + wz * wz)):
        return False
    a, b = _closest_params(px, py, pz, fx, fy, fz, q0x, q0y, q0z, q1x, q1y, q1z)
    if a <= _SNAP or a > _KINK_ZONE:
        return False  # clamped at p (no separate minimum), or a line contact (both count)
    dx = (px + a * ux) - (q0x + b * (q1x - q0x))
    dy = (py + a * uy) - (q0y + b * (q1y - q0y))
    dz = (pz + a * uz) - (q0z + b * (q1z - q0z))
    dn = np.sqrt(dx * dx + dy * dy + dz * dz)
    return dn < d or (dn == d and wins_tie)


@njit(cache=True)
def _segment_distances(x, elements, pairs, out_s, out_t, out_d):
    """Closest-point parameters and centreline distance for each pair (testing, diagnostics)."""
    for k in range(pairs.shape[0]):
        out_s[k], out_t[k], out_d[k] = _segment_pair_distance(x, elements, pairs[k, 0], pairs[k, 1])


@njit(cache=True)
def _excluded(i, j, elements, elem_fibre, elem_s_lo, elem_s_hi, radius, exclusion_factor):
    """True if elements i and j may not be in contact (shared node or close along one fibre)."""
    a0 = elements[i, 0]
    a1 = elements[i, 1]
    b0 = elements[j, 0]
    b1 = elements[j, 1]
    if a0 == b0 or a0 == b1 or a1 == b0 or a1 == b1:
        return True
    if elem_fibre[i] == elem_fibre[j]:
        gap = max(elem_s_lo[i], elem_s_lo[j]) - min(elem_s_hi[i], elem_s_hi[j])
        if gap < exclusion_factor * (radius[i] + radius[j]):
            return True
    return False


@njit(cache=True)
def _surface_distance(x, elements, radius, i, j):
    """Distance between the surfaces of segments i and j (negative: overlap) [m]."""
    return _segment_pair_distance(x, elements, i, j)[2] - radius[i] - radius[j]


@njit(cache=True)
def _pair_gaps(x, elements, radius, pairs, out_gap):
    """A lower bound of each pair's surface gap [m] into ``out_gap`` (the skip bounds).

    The gap at the closest points of :func:`_closest_params`, which are exact up to
    round-off except for nearly parallel segments (``sin^2 <= _PARALLEL_SIN2``): there
    the middle of the overlap is taken, whose distance exceeds the minimum by at most
    ``sin · (L_i + L_j)``, subtracted. (Scalar loads, no helper taking arrays: see pass 1 of
    :func:`_pair_forces`; ``prange``: threads in ``_pair_gaps_par``, the same values.)
    """
    par_tol = np.sqrt(_PARALLEL_SIN2)
    for k in prange(pairs.shape[0]):
        i = pairs[k, 0]
        j = pairs[k, 1]
        a0 = elements[i, 0]
        a1 = elements[i, 1]
        b0 = elements[j, 0]
        b1 = elements[j, 1]
        p0x = x[a0, 0]
        p0y = x[a0, 1]
        p0z = x[a0, 2]
        ux = x[a1, 0] - p0x
        uy = x[a1, 1] - p0y
        uz = x[a1, 2] - p0z
        q0x = x[b0, 0]
        q0y = x[b0, 1]
        q0z = x[b0, 2]
        wx = x[b1, 0] - q0x
        wy = x[b1, 1] - q0y
        wz = x[b1, 2] - q0z
        s, t = _closest_params(p0x, p0y, p0z, x[a1, 0], x[a1, 1], x[a1, 2], q0x, q0y, q0z, x[b1, 0], x[b1, 1],
                               x[b1, 2])
        dx = (p0x + s * ux) - (q0x + t * wx)
        dy = (p0y + s * uy) - (q0y + t * wy)
        dz = (p0z + s * uz) - (q0z + t * wz)
        g = np.sqrt(dx * dx + dy * dy + dz * dz) - radius[i] - radius[j]
        aa = ux * ux + uy * uy + uz * uz
        ee = wx * wx + wy * wy + wz * wz
        bb = ux * wx + uy * wy + uz * wz
        if aa * ee - bb * bb <= _PARALLEL_SIN2 * aa * ee:
            g -= par_tol * (np.sqrt(aa) + np.sqrt(ee))
        out_gap[k] = g


#: :func:`_pair_gaps` over numba threads (the same values).
_pair_gaps_par = parallel_twin(_pair_gaps, "_pair_gaps_par")


@njit(cache=True)
def _merge_pairs(old_pairs, hot, hot_pairs):
    """The pair list after a partial rebuild and the elements whose pairs changed.

    ``old_pairs`` (P, 2) and ``hot_pairs`` (the search's pairs of the ``hot`` elements) sorted
    lexicographically. Returns ``(pairs, changed, src)``: the old pairs of two elements not hot
    merged in order with the hot pairs; (E,) bool — both elements of every pair in one list and
    not the other (a pair that left or joined; most of a hot element's pairs stay); and for each
    merged pair its row in ``hot_pairs``, or -1 for a kept old pair.
    """
    changed = np.zeros(hot.shape[0], np.bool_)
    n_old = old_pairs.shape[0]
    n_hot = hot_pairs.shape[0]
    n_keep = 0
    for k in range(n_old):
        if not (hot[old_pairs[k, 0]] or hot[old_pairs[k, 1]]):
            n_keep += 1
    out = np.empty((n_keep + n_hot, 2), np.int64)
    src = np.empty(n_keep + n_hot, np.int64)
    a = 0
    b = 0
    r = 0
    while a < n_old or b < n_hot:
        same = b < n_hot and a < n_old and old_pairs[a, 0] == hot_pairs[b, 0] and old_pairs[a, 1] == hot_pairs[b, 1]
        if not same and (b >= n_hot or (a < n_old and (old_pairs[a, 0] < hot_pairs[b, 0] or (
                old_pairs[a, 0] == hot_pairs[b, 0] and old_pairs[a, 1] < hot_pairs[b, 1])))):
            i = old_pairs[a, 0]
            j = old_pairs[a, 1]
            if hot[i] or hot[j]:  # left the list
                changed[i] = True
                changed[j] = True
            else:
                out[r, 0] = i
                out[r, 1] = j
                src[r] = -1
                r += 1
            a += 1
            continue
        if same:  # in both lists
            a += 1
        else:  # joined the list
            changed[hot_pairs[b, 0]] = True
            changed[hot_pairs[b, 1]] = True
        out[r, 0] = hot_pairs[b, 0]
        out[r, 1] = hot_pairs[b, 1]
        src[r] = b
        r += 1
        b += 1
    return out, changed, src


@njit(cache=True)
def _merge_partial(old_pairs, hot, hot_pairs, hot_gaps, x, elements, radius, parallel=False):
    """The pair list after a partial build (:func:`_merge_pairs`) with its gaps: the kept old
    pairs' now (as :func:`_pair_gaps`), the searched pairs' ``hot_gaps``: ``(pairs (P, 2), gaps (P,))``."""
    out, _, src = _merge_pairs(old_pairs, hot, hot_pairs)
    n_keep = 0
    for r in range(src.shape[0]):
        if src[r] < 0:
            n_keep += 1
    kept = np.empty((n_keep, 2), np.int64)
    m = 0
    for r in range(src.shape[0]):
        if src[r] < 0:
            kept[m, 0] = out[r, 0]
            kept[m, 1] = out[r, 1]
            m += 1
    g_kept = np.empty(n_keep)
    if parallel:
        _pair_gaps_par(x, elements, radius, kept, g_kept)
    else:
        _pair_gaps(x, elements, radius, kept, g_kept)
    gaps = np.empty(src.shape[0])
    m = 0
    for r in range(src.shape[0]):
        if src[r] < 0:
            gaps[r] = g_kept[m]
            m += 1
        else:
            gaps[r] = hot_gaps[src[r]]
    return out, gaps


@njit(cache=True)
def _brute_force_pairs(x, elements, radius, skin, elem_fibre, elem_s_lo, elem_s_hi, exclusion_factor):
    """All-pairs reference for ``_build_pairs`` (tests only): same box and distance criteria."""
    n_el = elements.shape[0]
    out = []
    for i in range(n_el):
        for j in range(i + 1, n_el):
            ok = True
            for d in range(3):
                ia0 = x[elements[i, 0], d]
                ia1 = x[elements[i, 1], d]
                ja0 = x[elements[j, 0], d]
                ja1 = x[elements[j, 1], d]
                ri = radius[i] + 0.5 * skin
                rj = radius[j] + 0.5 * skin
                if min(ia0, ia1) - ri > max(ja0, ja1) + rj or min(ja0, ja1) - rj > max(ia0, ia1) + ri:
                    ok = False
            if ok and not _excluded(i, j, elements, elem_fibre, elem_s_lo, elem_s_hi, radius, exclusion_factor):
                if _surface_distance(x, elements, radius, i, j) <= skin:
                    out.append((i, j))
    res = np.empty((len(out), 2), np.int64)
    for k in range(len(out)):
        res[k, 0] = out[k][0]
        res[k, 1] = out[k][1]
    return res


@njit(cache=True, inline="always")
def _carry_history(old_ut, old_slip, old_off, p, new_ut, new_slip, new_off, new_live, w):
    """Row p's friction history (stick spring, slip, overclosure offset) into row w, ``_LIVE``
    where it holds any (a pair of a rebuilt list, or an entry of the node-chain contact)."""
    new_ut[w, 0] = old_ut[p, 0]
    new_ut[w, 1] = old_ut[p, 1]
    new_ut[w, 2] = old_ut[p, 2]
    new_slip[w] = old_slip[p]
    new_off[w] = old_off[p]
    held = old_slip[p] or old_ut[p, 0] != 0.0 or old_ut[p, 1] != 0.0 or old_ut[p, 2] != 0.0
    new_live[w] = _LIVE if held else 0


@njit(cache=True, inline="always")
def _no_history(new_ut, new_slip, new_off, new_live, w):
    """Row w starts without friction history."""
    new_ut[w, 0] = 0.0
    new_ut[w, 1] = 0.0
    new_ut[w, 2] = 0.0
    new_slip[w] = False
    new_off[w] = 0.0
    new_live[w] = 0


@njit(cache=True)
def _transfer_history(old_pairs, new_pairs, n_el, old_ut, old_slip, old_off, new_ut, new_slip, new_off, new_live):
    """Carry friction history (and overclosure offsets) over to a rebuilt pair list.

    Both lists are sorted by key ``i * n_el + j``; pairs that left the list lose
    their history (they are farther apart than the skin, hence out of contact).
    ``new_live`` receives the pair kernel's ``_LIVE`` flag where a carried history is not 0 (the
    new list's forces start at 0).
    """
    n_old = old_pairs.shape[0]
    q = 0  # merge walk: both lists ascend in key
    for k in range(new_pairs.shape[0]):
        key = new_pairs[k, 0] * n_el + new_pairs[k, 1]
        while q < n_old and old_pairs[q, 0] * n_el + old_pairs[q, 1] < key:
            q += 1
        if q < n_old and old_pairs[q, 0] * n_el + old_pairs[q, 1] == key:
            _carry_history(old_ut, old_slip, old_off, q, new_ut, new_slip, new_off, new_live, k)
        else:
            _no_history(new_ut, new_slip, new_off, new_live, k)


_SM_CUT = 6.0  # soft group minimum: pairs with shares below exp(-6) of the deepest pair's drop out (12: the same energy balance, 1.2x the pair cost)
_LIVE = 1  # p_live bit: the pair holds forces or friction history (p_fn, p_fd, p_ft, ut, slip not all 0)
_BELOW_CUT = 2  # p_live bit: this step's geff is below the cut (the pair can act; set by pass 1)
_LB_TOL = 1e-9  # a gap lower bound must exceed this fraction of r_i + r_j to skip a pair (round-off)


@njit(cache=True, inline="always")
def _prev_power(k, elements, pairs, v, p_fd, p_ft, p_n, p_s, p_t):
    """Power of pair k's damping and of its friction force of the last evaluation at velocities v.

    ``(P_d, P_f)`` [W]: the forces ``p_fd[k] n`` and ``p_ft[k]`` on element i (minus on j) at the
    stored closest points against the relative velocity of those points, equal to the sum over
    the four nodes of the scattered force times the node velocity.
    """
    fd = p_fd[k]
    ftx = p_ft[k, 0]
    fty = p_ft[k, 1]
    ftz = p_ft[k, 2]
    if fd == 0.0 and ftx == 0.0 and fty == 0.0 and ftz == 0.0:
        return 0.0, 0.0
    a0 = elements[pairs[k, 0], 0]
    a1 = elements[pairs[k, 0], 1]
    b0 = elements[pairs[k, 1], 0]
    b1 = elements[pairs[k, 1], 1]
    s = p_s[k]
    t = p_t[k]
    vx = (1.0 - s) * v[a0, 0] + s * v[a1, 0] - (1.0 - t) * v[b0, 0] - t * v[b1, 0]
    vy = (1.0 - s) * v[a0, 1] + s * v[a1, 1] - (1.0 - t) * v[b0, 1] - t * v[b1, 1]
    vz = (1.0 - s) * v[a0, 2] + s * v[a1, 2] - (1.0 - t) * v[b0, 2] - t * v[b1, 2]
    return (fd * (p_n[k, 0] * vx + p_n[k, 1] * vy + p_n[k, 2] * vz),
            ftx * vx + fty * vy + ftz * vz)


@njit(cache=True)
def _live_flags(ut, slip, p_fn, p_fd, p_ft, out):
    """``out[k] = _LIVE`` where pair k holds forces or friction history, else 0 (``p_live`` of
    :func:`_pair_forces`, after the pair arrays were set outside it)."""
    for k in range(out.shape[0]):
        held = (p_fn[k] != 0.0 or p_fd[k] != 0.0 or slip[k] or ut[k, 0] != 0.0 or ut[k, 1] != 0.0
                or ut[k, 2] != 0.0 or p_ft[k, 0] != 0.0 or p_ft[k, 1] != 0.0 or p_ft[k, 2] != 0.0)
        out[k] = _LIVE if held else 0


@njit(cache=True)
def _pending_work(elements, pairs, v, p_fd, p_ft, p_n, p_s, p_t, dt):
    """Second half of the last step's damping and friction work at velocities v (see ``_pair_forces``).

    Returns ``(damping_J, friction_J)``; used before a pair-list rebuild drops the pair arrays.
    """
    e_d = 0.0
    e_f = 0.0
    for k in range(pairs.shape[0]):
        pd, pf = _prev_power(k, elements, pairs, v, p_fd, p_ft, p_n, p_s, p_t)
        e_d -= 0.5 * dt * pd
        e_f -= 0.5 * dt * pf
    return e_d, e_f








@njit(cache=True)
def _pair_forces(
    x, v, elements, radius, node_mass, pairs, g_start, g_ent, grp_a, grp_b, g_mark, g_sw, use_groups, drop_end,
    nbr_node,
    ut, slip, off, off_weight, off_weight_prev,
    kn, kt, zeta, mu_s, mu_k, dt,
    p_fn, p_ft, p_n, p_s, p_t, p_gap, p_fd, g_ref, disp_el, sigma, work, slots, smooth, p_live,
):
    """Penalty normal force, contact damping and Coulomb friction for each candidate pair.

    Contact potential
    -----------------
    ``sum over groups G of a_G (kn / 2) min_{k in G}(g_k, 0)^2``: a group is one element
    and one partner fibre chain, ``(e, C)``, and holds the candidate pairs of ``e`` with
    elements of ``C``; every pair belongs to two groups (one per side). Each group term is
    the minimum of continuous gaps, hence continuous while the closest point passes from
    one element of ``C`` to the next (kinks, nodes, stepping contacts between nearly
    parallel chains): no contact switches on or off at a finite depth, so the force is
    conservative. Its gradient is the gradient of the minimising pair's gap at fixed
    closest-point parameters (envelope theorem), so each pair acts with the weight
    ``w = sum of a_G over the groups it minimises``. The side weight ``a_G`` (``g_sw``)
    is constant per group: 1/2 from both sides between chains of similar element lengths,
    1 from the finer and 0 from the coarser side otherwise (a coarse element touches many
    elements of a fine chain at once: one minimum over them would hop between near-equal
    line-contact points). A contact at an element node of one chain is counted by both
    elements there (up to ``1.5 kn``).

    With ``smooth = w > 0`` (and groups) the minimum is soft: ``M_G = g_min - w log sum_k
    exp(-(g_k - g_min) / w)`` over the group's pairs and the potential ``a_G (kn / 2) min(M_G, 0)^2``,
    smooth in the gaps. Each pair acts with its share ``a_G sigma_k`` of the group force ``-kn M_G``,
    ``sigma_k = dM_G/dg_k = exp(-(g_k - g_min) / w) / sum`` (the shares sum to 1). ``M_G`` lies
    below the smallest gap by at most ``w log n`` for n equal gaps (surfaces touch up to that
    much early; initial contact kept stress-free is offset for it, see
    :meth:`solver.contact.BeamContact.prepare`). Pairs ``_SM_CUT w`` above their group minima
    carry no share (below ``exp(-_SM_CUT)``) and skip the closest points when provably so. The
    shares move smoothly where a hard minimum hops between the near-equal pairs of a line
    contact; each hop is a kink that the explicit step crosses with an energy error (see
    :class:`solver.contact.BeamContact`, ``smoothing_m``).

    Parameters
    ----------
    x, v : (N, 3) float64 — positions [m], velocities [m/s].
    elements : (E, 2) int64; radius : (E,) [m]; node_mass : (N,) [kg].
    pairs : (P, 2) int64 candidate pairs.
    g_start, g_ent : (n_grp + 1,), (2 P,) int64 — the groups' pair ends (:func:`_group_ends`):
        a group is one element and one partner fibre chain; end ``2 k`` is pair k seen from element
        i (group of i with the chain of j), ``2 k + 1`` from element j.
    grp_a, grp_b : (P,) int64 — the group of each pair's two ends (:func:`_pair_groups`);
        g_mark : (n_grp,) uint8, all 0 on entry and on return (pass 1 marks the groups of the
        pairs below the cut, pass 2 visits only those and clears the marks).
    g_sw : (n_grp,) float64 — side weight ``a_G`` of each group (a pair's two add up to 1).
    use_groups : bool — True: the group-minimum potential above; False: the node rules
        (weight 1 or 0): a contact clamped to a shared node is kept by one element only
        (``drop_end``, ``nbr_node``: see :func:`_closer_past_node`) and of two minima at a concave
        kink only the deeper (:func:`_deeper_past_node`). The rules count a contact at a node
        exactly once, but switch contacts on and off at a finite depth where minima of
        kinked chains swap (energy appears without work).
    drop_end : (E, 2) bool; nbr_node : (E, 2) int64 — node-rule inputs (unused with groups).
    ut : (P, 3) tangential spring displacement [m] (history, updated in place).
    slip : (P,) bool slip state (history, updated); off : (P,) initial overclosure [m] (<= 0).
    p_gap : (P,) on entry the gaps of the previous step (NaN: unknown), on return the gaps now.
    off_weight, off_weight_prev : weight of ``off`` now and at the previous step (ramp-out).
    kn, kt : normal and tangential penalty stiffness [N/m]; zeta : damping ratio;
    mu_s, mu_k : static and kinetic friction coefficients; dt : step [s].
    p_fn (P,), p_ft (P, 3), p_n (P, 3), p_s, p_t, p_gap (P,) : outputs per pair —
        normal force [N] (0 if inactive), friction force on element i [N], unit
        normal from j to i, closest-point parameters, gap [m].
    p_fd : (P,) the normal damping part of ``p_fn`` [N]. On entry ``p_fd``, ``p_ft``, ``p_n``,
        ``p_s``, ``p_t`` hold the previous step's values (zeros after a rebuild).
    g_ref : (P,) each pair's gap at the positions of the last pair-list build [m] (``-inf``:
        unknown); disp_el : (E,) each element's largest node residual displacement since then
        [m], from an affine map ``X -> F X + c`` of the motion since the build whose smallest
        singular value is ``sigma`` (> 0; a translation: ``sigma = 1``; see
        :func:`_map_residuals`). A pair with ``sigma (g_ref + R) - R - disp_el[i] - disp_el[j] > 0``
        (``R = r_i + r_j``) is provably apart and skipped: no closest points,
        ``p_gap`` holds that positive lower bound, ``p_s``, ``p_t``, ``p_n`` keep stale
        values (its forces are 0, as they would be). The results are unchanged.
    work : (2, P) float64 scratch (no allocation per step); slots : (2 P, 2) float64 scratch
        (per pair end: its weight and weight x group minimum from that end's group).
    smooth : soft-minimum width [m] (groups only; 0: the hard minimum).
    p_live : (P,) uint8 flags, updated in place: bit ``_LIVE`` where the pair holds forces or
        friction history (must be set on entry wherever ``p_fn``, ``p_fd``, ``p_ft``, ``ut`` or
        ``slip`` are not 0, may be set elsewhere: :func:`_live_flags`, :func:`_transfer_history`),
        bit ``_BELOW_CUT`` (this step's gap can act).
        Pairs without ``_LIVE`` are neither read nor reset, the memory traffic of most pairs.

    Returns
    -------
    (elastic_J, damping_dissipated_J, friction_dissipated_J, overclosure_work_J)
        stored elastic energy now and this step's increments. The damping and friction
        work of a step's force ``F_n`` is booked half now, ``F_n · v_{n-1/2} dt / 2``, and half
        at the next call, ``F_n · v_{n+1/2} dt / 2`` from the entry values above (the
        integrator's work of a force is ``F_n · (x_{n+1} - x_{n-1}) / 2``); before a rebuild
        the caller books that half with :func:`_pending_work`. A stick spring released when
        its pair stops minimising a group counts as dissipated.

    Each pair (pass 1, 3) or group (pass 2) writes only its own entries and adds its energy
    terms to sums: :func:`_pair_forces_par` runs the three passes over threads with the same
    forces (the energies are reductions there, equal up to round-off).
    """
    n_p = pairs.shape[0]
    geff = work[0]
    w = work[1]
    e_d_prev = 0.0  # previous step's second halves of damping and friction work
    e_f_prev = 0.0
    e_off = 0.0
    soft = use_groups and smooth > 0.0
    cut = _SM_CUT * smooth if soft else 0.0  # (soft: pairs this far above a group minimum carry no share)
    store_lb = not use_groups or off_weight != off_weight_prev
    # --- pass 1: the previous step's second half of work; closest points, gaps, normals
    for k in prange(n_p):  # serial here, threads in _pair_forces_par
        # (no helper calls taking arrays per pair: numba's reference counting of each array
        # argument costs more than the arithmetic)
        live = p_live[k] & _LIVE  # (the flag byte spares most pairs the loads of their zero state)
        if not use_groups:
            w[k] = 0.0
        dd = 0.0
        df = 0.0
        if live and (p_fd[k] != 0.0 or p_ft[k, 0] != 0.0 or p_ft[k, 1] != 0.0 or p_ft[k, 2] != 0.0):
            pd, pf = _prev_power(k, elements, pairs, v, p_fd, p_ft, p_n, p_s, p_t)
            dd = -0.5 * dt * pd
            df = -0.5 * dt * pf
        e_d_prev += dd
        e_f_prev += df
        i = pairs[k, 0]
        j = pairs[k, 1]
        # provably apart: the gap is >= sigma (g_ref + R) - R - disp_el[i] - disp_el[j] (an affine
        # map with smallest singular value sigma plus residuals; each point of a segment has at most
        # its nodes' largest residual); a positive bound means no force and
        # no ramp work, unless the previous gap is negative or unknown (NaN) during a ramp-out
        rr = radius[i] + radius[j]
        lb = sigma * (g_ref[k] + rr) - rr - disp_el[i] - disp_el[j]
        if lb > _LB_TOL * (radius[i] + radius[j]) + cut and not (
                off_weight != off_weight_prev and off[k] != 0.0 and not p_gap[k] >= 0.0):
            p_gap[k] = lb
            if store_lb:  # (geff of a pair not below the cut: read by the node rules and while ramping)
                geff[k] = lb
            if live:
                p_fn[k] = 0.0
            p_live[k] = live  # (not below the cut)
            continue
        a0 = elements[i, 0]
        a1 = elements[i, 1]
        b0 = elements[j, 0]
        b1 = elements[j, 1]
        if use_groups:  # contact points: nearly parallel pairs at the middle of their overlap
            s, t, _ = _contact_point(x[a0, 0], x[a0, 1], x[a0, 2], x[a1, 0], x[a1, 1], x[a1, 2],
                                     x[b0, 0], x[b0, 1], x[b0, 2], x[b1, 0], x[b1, 1], x[b1, 2], False)
        else:  # (the node rules work on the exact closest points)
            s, t = _closest_params(x[a0, 0], x[a0, 1], x[a0, 2], x[a1, 0], x[a1, 1], x[a1, 2],
                                   x[b0, 0], x[b0, 1], x[b0, 2], x[b1, 0], x[b1, 1], x[b1, 2])
        if s < _SNAP:
            s = 0.0
        elif s > 1.0 - _SNAP:
            s = 1.0
        if t < _SNAP:
            t = 0.0
        elif t > 1.0 - _SNAP:
            t = 1.0
        p_s[k] = s
        p_t[k] = t
        cx = (x[a0, 0] + s * (x[a1, 0] - x[a0, 0])) - (x[b0, 0] + t * (x[b1, 0] - x[b0, 0]))
        cy = (x[a0, 1] + s * (x[a1, 1] - x[a0, 1])) - (x[b0, 1] + t * (x[b1, 1] - x[b0, 1]))
        cz = (x[a0, 2] + s * (x[a1, 2] - x[a0, 2])) - (x[b0, 2] + t * (x[b1, 2] - x[b0, 2]))
        d = np.sqrt(cx * cx + cy * cy + cz * cz)
        gap = d - radius[i] - radius[j]
        g_prev = p_gap[k]  # gap at the previous step (NaN right after a rebuild)
        if not np.isfinite(g_prev):
            g_prev = gap
        p_gap[k] = gap
        ge = gap - off[k] * off_weight
        geff[k] = ge
        fr = 0.0  # ramp work
        if ge < cut:
            live |= _BELOW_CUT
            if use_groups:  # its groups can act (threads may store the same 1 twice)
                g_mark[grp_a[k]] = 1
                g_mark[grp_b[k]] = 1
        if off[k] != 0.0 and off_weight != off_weight_prev:
            # energy the ramp-out of an initial overclosure puts in over the last step: the
            # weight change at the old and new positions, averaged (second order, consistent
            # with the integrator's trapezoidal work of the contact forces); weighted below
            fr = 0.25 * kn * (_neg2(gap - off[k] * off_weight) - _neg2(gap - off[k] * off_weight_prev)
                              + _neg2(g_prev - off[k] * off_weight)
                              - _neg2(g_prev - off[k] * off_weight_prev))
            if fr != 0.0:
                live |= _LIVE
        if live & _LIVE:  # (a pair without the flag has p_fn = 0 already)
            p_fn[k] = fr
        p_live[k] = live
        if ge >= cut and fr == 0.0:
            continue  # apart, no ramp work: no force whatever its weight (pass 3 resets it), so
            # neither the normal nor the node rules are needed (p_n stays stale)
        if d > 1e-12 * (radius[i] + radius[j]):
            nx = cx / d
            ny = cy / d
            nz = cz / d
        else:  # centrelines intersect: normal perpendicular to both axes
            ux = x[a1, 0] - x[a0, 0]
            uy = x[a1, 1] - x[a0, 1]
            uz = x[a1, 2] - x[a0, 2]
            wx = x[b1, 0] - x[b0, 0]
            wy = x[b1, 1] - x[b0, 1]
            wz = x[b1, 2] - x[b0, 2]
            nx = uy * wz - uz * wy
            ny = uz * wx - ux * wz
            nz = ux * wy - uy * wx
            nn = np.sqrt(nx * nx + ny * ny + nz * nz)
            if nn <= 0.0:  # parallel too: any perpendicular of u
                if abs(ux) < abs(uy):
                    nx, ny, nz = 0.0, -uz, uy
                else:
                    nx, ny, nz = -uz, 0.0, ux
                nn = np.sqrt(nx * nx + ny * ny + nz * nz)
            nx /= nn
            ny /= nn
            nz /= nn
        p_n[k, 0] = nx
        p_n[k, 1] = ny
        p_n[k, 2] = nz
        if not use_groups:
            cix = x[a0, 0] + s * (x[a1, 0] - x[a0, 0])
            ciy = x[a0, 1] + s * (x[a1, 1] - x[a0, 1])
            ciz = x[a0, 2] + s * (x[a1, 2] - x[a0, 2])
            cjx = cix - cx
            cjy = ciy - cy
            cjz = ciz - cz
            # node rules (array reads here, scalar helpers: see the note at pass 1)
            dropped = False
            for side in range(2):  # a contact clamped to an element end (see _closer_past_node)
                e = i if side == 0 else j
                u = s if side == 0 else t
                if dropped or (u != 0.0 and u != 1.0):
                    continue
                end = 0 if u == 0.0 else 1
                nb = nbr_node[e, end]
                if drop_end[e, end]:
                    dropped = True
                elif nb >= 0:
                    p = elements[e, end]
                    qx, qy, qz = (cjx, cjy, cjz) if side == 0 else (cix, ciy, ciz)
                    dropped = _closer_past_node(x[p, 0], x[p, 1], x[p, 2], x[nb, 0], x[nb, 1], x[nb, 2],
                                                qx, qy, qz)
            for side in range(2 if not dropped and geff[k] < 0.0 else 0):  # two minima at a kink
                e = i if side == 0 else j
                u = s if side == 0 else t
                q0 = b0 if side == 0 else a0
                q1 = b1 if side == 0 else a1
                qx, qy, qz = (cjx, cjy, cjz) if side == 0 else (cix, ciy, ciz)
                for end in range(2):
                    nb = nbr_node[e, end]
                    own = u if end == 0 else 1.0 - u  # parameter distance of this foot from the node
                    if dropped or nb < 0 or own == 0.0 or own > _KINK_ZONE:
                        continue
                    p = elements[e, end]
                    dropped = _deeper_past_node(
                        x[p, 0], x[p, 1], x[p, 2], x[nb, 0], x[nb, 1], x[nb, 2], qx, qy, qz,
                        x[q0, 0], x[q0, 1], x[q0, 2], x[q1, 0], x[q1, 1], x[q1, 2], d, nb < elements[e, 1 - end])
            w[k] = 0.0 if dropped else 1.0
    # --- pass 2: each group's minimum (hard: its minimising pair, ties: the lowest pair index), or
    # the soft one M_G = g_min - w log sum_k exp(-(g_k - g_min) / w) and the shares
    # dM_G/dg_k = exp(-(g_k - g_min) / w) / sum (w = smooth; they sum to 1), group by group over
    # the group's ends (g_start, g_ent: ascending pair index in each group). Only the pairs that
    # can act take part: below the cut (hard: penetrating), or all while an initial overclosure
    # ramps out (their ramp work counts by group weight). Each end's slot receives the pair's
    # weight a_G sigma_k from that group (slots[e, 0]) and a_G sigma_k M_G (slots[e, 1]); a group
    # writes only its own ends (threads: one group each). A pair below the cut has both its
    # groups' slots written this step; the others' slots are stale and never read.
    e_grp = 0.0
    ramping = use_groups and off_weight != off_weight_prev
    n_g = g_start.shape[0] - 1 if use_groups else 0
    for g in prange(n_g):
        if g_mark[g] != 0:
            g_mark[g] = 0
        elif not ramping:
            continue  # no pair of this group below the cut (its ends not even read)
        lo = g_start[g]
        hi = g_start[g + 1]
        gm = np.inf
        q_min = -1
        for q in range(lo, hi):
            kq = g_ent[q] >> 1
            if ramping or p_live[kq] & _BELOW_CUT:  # (else its geff may be stale: not stored when skipped)
                ge = geff[kq]
                if ge < gm:  # (ties: the first, the lowest pair index)
                    gm = ge
                    q_min = q
        if q_min < 0:
            continue  # no pair of this group can act
        a_g = g_sw[g]
        eg = 0.0
        if soft:
            inv = 1.0 / smooth
            acc = 0.0
            for q in range(lo, hi):
                e = g_ent[q]
                ex = 0.0
                if ramping or p_live[e >> 1] & _BELOW_CUT:
                    dd = (geff[e >> 1] - gm) * inv
                    if dd < _SM_CUT:
                        ex = np.exp(-dd)
                slots[e, 0] = ex
                acc += ex
            mg = gm - smooth * np.log(acc)
            for q in range(lo, hi):
                e = g_ent[q]
                k = e >> 1
                if mg < 0.0:
                    sg = slots[e, 0] / acc * a_g  # a_G dM_G/dg_k
                    eg += 0.5 * sg * kn * mg * mg  # (a group's shares sum to a_G)
                else:
                    sg = 0.0
                slots[e, 0] = sg
                slots[e, 1] = sg * mg
        else:
            for q in range(lo, hi):
                e = g_ent[q]
                slots[e, 0] = a_g if q == q_min else 0.0
                slots[e, 1] = 0.0
        e_grp += eg
    # --- pass 3: forces of the pairs that minimise a group and penetrate
    e_el = 0.0
    e_damp = 0.0
    e_fric = 0.0
    for k in prange(n_p):
        qe = 0.0
        qd = 0.0
        qf = 0.0
        live = p_live[k]
        ck = 0.0
        if use_groups:
            if ramping or live & _BELOW_CUT:  # (both groups' slots written in pass 2)
                wk = slots[2 * k, 0] + slots[2 * k + 1, 0]
                ck = slots[2 * k, 1] + slots[2 * k + 1, 1] if soft else geff[k]
                e_off += wk * p_fn[k]  # ramp-out work, by the pair's shares (or group weights)
            else:
                wk = 0.0
        else:
            wk = w[k]
            ck = geff[k]
            e_off += wk * p_fn[k]  # (node rules: weight 1 or 0)
        if wk == 0.0 or ck >= 0.0:  # (hard: ck = geff)
            if not live & _LIVE:
                continue  # nothing to reset (most pairs apart: no loads, no stores)
            p_live[k] = live & ~_LIVE
            qf = 0.5 * kt * (ut[k, 0] ** 2 + ut[k, 1] ** 2 + ut[k, 2] ** 2)  # stick spring released
            p_fn[k] = 0.0
            p_fd[k] = 0.0
            p_ft[k, 0] = 0.0
            p_ft[k, 1] = 0.0
            p_ft[k, 2] = 0.0
            ut[k, 0] = 0.0
            ut[k, 1] = 0.0
            ut[k, 2] = 0.0
            slip[k] = False
        else:
            i = pairs[k, 0]
            j = pairs[k, 1]
            a0 = elements[i, 0]
            a1 = elements[i, 1]
            b0 = elements[j, 0]
            b1 = elements[j, 1]
            s = p_s[k]
            t = p_t[k]
            nx = p_n[k, 0]
            ny = p_n[k, 1]
            nz = p_n[k, 2]
            p_live[k] = live | _LIVE
            kw = wk * kn
            # relative velocity of the closest point of i with respect to that of j
            vx = (v[a0, 0] + s * (v[a1, 0] - v[a0, 0])) - (v[b0, 0] + t * (v[b1, 0] - v[b0, 0]))
            vy = (v[a0, 1] + s * (v[a1, 1] - v[a0, 1])) - (v[b0, 1] + t * (v[b1, 1] - v[b0, 1]))
            vz = (v[a0, 2] + s * (v[a1, 2] - v[a0, 2])) - (v[b0, 2] + t * (v[b1, 2] - v[b0, 2]))
            vn = vx * nx + vy * ny + vz * nz
            mi = (1.0 - s) * node_mass[a0] + s * node_mass[a1]
            mj = (1.0 - t) * node_mass[b0] + t * node_mass[b1]
            meff, fn, f_d = _damped_normal(-kn * ck if soft else -kw * geff[k], kw, zeta, mi, mj, vn)
            p_fn[k] = fn
            p_fd[k] = f_d
            qe = 0.0 if soft else 0.5 * kw * geff[k] * geff[k]  # (soft: e_grp)
            qd = -0.5 * f_d * vn * dt
            qf = 0.0
            # --- friction: elastic stick spring with Coulomb cap ---
            vtx = vx - vn * nx
            vty = vy - vn * ny
            vtz = vz - vn * nz
            ftx, fty, ftz, ux, uy, uz, sl, qf, e_t_new = _stick_spring_step(
                ut[k, 0], ut[k, 1], ut[k, 2], nx, ny, nz, vtx, vty, vtz, kt, zeta, meff,
                (mu_k if slip[k] else mu_s) * fn, mu_s > 0.0 or mu_k > 0.0, dt)
            slip[k] = sl
            qe += e_t_new
            ut[k, 0] = ux
            ut[k, 1] = uy
            ut[k, 2] = uz
            p_ft[k, 0] = ftx
            p_ft[k, 1] = fty
            p_ft[k, 2] = ftz
        e_el += qe
        e_damp += qd
        e_fric += qf
    e_damp += e_d_prev
    e_fric += e_f_prev
    return e_el + e_grp, e_damp, e_fric, e_off


#: :func:`_pair_forces` with its three passes over numba threads (``prange``): the same results.
_pair_forces_par = parallel_twin(_pair_forces, "_pair_forces_par")


@njit(cache=True)
def _csr_by(pairs, side, n_el, elem_chain):
    """Pair indices grouped by element ``pairs[:, side]`` (counting sort, list order kept):
    ``(start (n_el + 1,), list (P,), chain of the other end (P,))``."""
    n_p = pairs.shape[0]
    start = np.zeros(n_el + 1, np.int64)
    for k in range(n_p):
        start[pairs[k, side] + 1] += 1
    for e in range(n_el):
        start[e + 1] += start[e]
    fill = start[:-1].copy()
    lst = np.empty(n_p, np.int64)
    key = np.empty(n_p, np.int64)
    for k in range(n_p):
        e = pairs[k, side]
        lst[fill[e]] = k
        key[fill[e]] = elem_chain[pairs[k, 1 - side]]
        fill[e] += 1
    return start, lst, key


@njit(cache=True)
def _groups_part(e_lo, e_hi, pairs, elem_chain, a_start, a_list, a_key, b_start, b_list, b_key, max_deg, grp_a,
                 grp_b):
    """Group ids, counted from 0, of the pair ends of elements ``e_lo <= e < e_hi`` into ``grp_a``
    (ends on side a, ``pairs[k, 0] = e``) and ``grp_b``; returns the part's number of groups.

    Each element's ends (from the two CSR lists ``a_*``, ``b_*``) are insertion-sorted by partner
    chain (already in order where chains are numbered along the elements) and numbered by chain;
    ``a_key``, ``b_key``: the partner chains of the lists (``a_key`` empty: read them).
    """
    n_p = pairs.shape[0]
    key = np.empty(max_deg, np.int64)
    ent = np.empty(max_deg, np.int64)
    n_grp = 0
    for e in range(e_lo, e_hi):
        m = 0
        for q in range(b_start[e], b_start[e + 1]):  # pairs (a, e): partner a
            key[m] = b_key[q]
            ent[m] = n_p + b_list[q]
            m += 1
        for q in range(a_start[e], a_start[e + 1]):  # pairs (e, b): partner b
            k = a_list[q]
            key[m] = a_key[q] if a_key.shape[0] > 0 else elem_chain[pairs[k, 1]]
            ent[m] = k
            m += 1
        for q in range(1, m):
            ke = key[q]
            en = ent[q]
            r = q - 1
            while r >= 0 and key[r] > ke:
                key[r + 1] = key[r]
                ent[r + 1] = ent[r]
                r -= 1
            key[r + 1] = ke
            ent[r + 1] = en
        for q in range(m):
            if q > 0 and key[q] != key[q - 1]:
                n_grp += 1
            if ent[q] >= n_p:
                grp_b[ent[q] - n_p] = n_grp
            else:
                grp_a[ent[q]] = n_grp
        if m > 0:
            n_grp += 1
    return n_grp


@njit(cache=True)
def _groups_offset(e_lo, e_hi, a_start, a_list, b_start, b_list, grp_a, grp_b, offset):
    """Add ``offset`` to the group ids of the pair ends of elements ``e_lo <= e < e_hi``."""
    if offset != 0 and e_hi > e_lo:
        for q in range(a_start[e_lo], a_start[e_hi]):
            grp_a[a_list[q]] += offset
        for q in range(b_start[e_lo], b_start[e_hi]):
            grp_b[b_list[q]] += offset


@njit(cache=True)
def _pair_groups_parts(pairs, elem_chain, parts, parallel):
    """:func:`_pair_groups` with the elements cut into ``parts`` (ranges), over threads if ``parallel``."""
    n_p = pairs.shape[0]
    n_el = parts[-1]
    for k in range(n_p):
        n_el = max(n_el, pairs[k, 0] + 1, pairs[k, 1] + 1)
    in_order = True  # sorted on the first element (a rebuilt list): side a needs no sort
    for k in range(1, n_p):
        if pairs[k, 0] < pairs[k - 1, 0]:
            in_order = False
            break
    if in_order:
        a_start = np.zeros(n_el + 1, np.int64)
        for k in range(n_p):
            a_start[pairs[k, 0] + 1] += 1
        for e in range(n_el):
            a_start[e + 1] += a_start[e]
        a_list = np.arange(n_p)
        a_key = np.empty(0, np.int64)
    else:
        a_start, a_list, a_key = _csr_by(pairs, 0, n_el, elem_chain)
    b_start, b_list, b_key = _csr_by(pairs, 1, n_el, elem_chain)
    max_deg = 1
    for e in range(n_el):
        max_deg = max(max_deg, a_start[e + 1] - a_start[e] + b_start[e + 1] - b_start[e])
    grp_a = np.empty(n_p, np.int64)
    grp_b = np.empty(n_p, np.int64)
    pp = parts.copy()
    pp[-1] = n_el
    cnt = np.zeros(pp.shape[0], np.int64)  # groups per part (the total last)
    if parallel:
        _groups_par(pairs, elem_chain, pp, a_start, a_list, a_key, b_start, b_list, b_key, max_deg, grp_a, grp_b,
                    cnt)
    else:
        _groups_ser(pairs, elem_chain, pp, a_start, a_list, a_key, b_start, b_list, b_key, max_deg, grp_a, grp_b,
                    cnt)
    return grp_a, grp_b, cnt[-1]


@njit(cache=True)
def _groups_ser(pairs, elem_chain, parts, a_start, a_list, a_key, b_start, b_list, b_key, max_deg, grp_a, grp_b, cnt):
    """The parts of :func:`_pair_groups_parts` (``prange``: in turn here, over threads in
    ``_groups_par``); ``cnt[-1]`` receives the number of groups."""
    n_t = parts.shape[0] - 1
    for t in prange(n_t):
        cnt[t] = _groups_part(parts[t], parts[t + 1], pairs, elem_chain, a_start, a_list, a_key, b_start, b_list,
                              b_key, max_deg, grp_a, grp_b)
    g0 = _exclusive_sum(cnt)
    for t in prange(n_t):
        _groups_offset(parts[t], parts[t + 1], a_start, a_list, b_start, b_list, grp_a, grp_b, g0[t])
    cnt[-1] = g0[-1]


#: :func:`_groups_ser` over numba threads, one part each (the same ids).
_groups_par = parallel_twin(_groups_ser, "_groups_par")


@njit(cache=True)
def _exclusive_sum(a):
    """Exclusive prefix sums of ``a`` (same length)."""
    out = np.empty_like(a)
    acc = 0
    for t in range(a.shape[0]):
        out[t] = acc
        acc += a[t]
    return out


@njit(cache=True)
def _pair_groups(pairs, elem_chain, n_chain):
    """Group ids of each pair seen from either element: one group per (element, partner chain).

    Returns ``(grp_a, grp_b, n_grp)``; ``grp_a[k]`` is the group of element ``pairs[k, 0]``
    with the chain of ``pairs[k, 1]``, ``grp_b[k]`` the reverse. Ids ascend with
    ``(element, partner chain)``. O(P): the pairs are grouped by each end's element (counting
    sorts; none for the first end of a sorted list) and each element's few ends insertion-sorted
    by partner chain (serial; :func:`_pair_groups_parts` cuts the elements into ranges, over
    threads: the same ids). Ring-spun yarn at 15 mm (2.3 M pairs): ~90 -> ~72 ms against one
    counting sort of all 2 P ends (3 mm: 1.05-1.1x).
    """
    parts = np.zeros(2, np.int64)
    return _pair_groups_parts(pairs, elem_chain, parts, False)


@njit(cache=True)
def _group_ends(grp_a, grp_b, n_grp):
    """Each group's pair ends, for the pair kernel's group-by-group pass (counting sort, O(P)).

    Returns ``(g_start (n_grp + 1,), g_ent (2 P,))``: the ends of group g are
    ``g_ent[g_start[g]:g_start[g + 1]]``, in ascending pair index, coded ``2 k`` (side a of pair k,
    group ``grp_a[k]``) and ``2 k + 1`` (side b, ``grp_b[k]``); the pair kernel's slots use the
    same codes.
    """
    n_p = grp_a.shape[0]
    start = np.zeros(n_grp + 1, np.int64)
    for k in range(n_p):
        start[grp_a[k] + 1] += 1
        start[grp_b[k] + 1] += 1
    for g in range(n_grp):
        start[g + 1] += start[g]
    fill = start[:-1].copy()
    ent = np.empty(2 * n_p, np.int64)
    for k in range(n_p):
        ga = grp_a[k]
        ent[fill[ga]] = 2 * k
        fill[ga] += 1
        gb = grp_b[k]
        ent[fill[gb]] = 2 * k + 1
        fill[gb] += 1
    return start, ent


@njit(cache=True)
def _side_weights(pairs, elem_chain, weight, grp_a, grp_b, out):
    """Each group's side weight ``out[g] = weight[chain of its element, partner chain]`` (n_grp,),
    written from the pairs' two ends (groups of :func:`_pair_groups`)."""
    for k in range(pairs.shape[0]):
        ca = elem_chain[pairs[k, 0]]
        cb = elem_chain[pairs[k, 1]]
        out[grp_a[k]] = weight[ca, cb]
        out[grp_b[k]] = weight[cb, ca]


@njit(cache=True)
def _scatter_forces(elements, pairs, p_fn, p_ft, p_n, p_s, p_t, f, x, p_fd, moving, p_live, cuts, bufs):
    """Add the pair forces to the nodes; returns the number of pairs with a normal force.

    With ``moving`` (the group pairing: nearly parallel pairs take their contact point at the
    middle of their overlap, :func:`segment_contact_point`), the elastic force ``p_fn - p_fd`` also
    acts through the contact point's own motion: ``(p_fn - p_fd) (n · (a1 - a0)) ds/dx`` on the four nodes, the
    term of the gap's gradient that the fixed-point forces leave out (without it the contact is not
    conservative: two kinked chains sliding along each other ended with a 31 % energy error). A pair
    whose damping cancels its normal force (``p_fn = 0``, ``p_fd = -f_el``) keeps that term: the
    damping acts along the normal only.

    The pairs ``cuts[q] <= k < cuts[q + 1]`` of part q > 0 add into ``bufs[q - 1]`` ((parts - 1, N, 3)
    scratch, zeroed here), those of part 0 into ``f``; then ``f += bufs[0] + bufs[1] + ...`` node by
    node. The parts run in turn here and over threads in ``_scatter_forces_par``: the same forces
    bit for bit for the same ``cuts``, whatever the number of threads.
    """
    n_t = cuts.shape[0] - 1
    cnt = np.zeros(max(n_t, 1), np.int64)
    for part in prange(n_t):
        out = f if part == 0 else bufs[part - 1]
        if part > 0:
            out[:] = 0.0
        n_act = 0
        for k in range(cuts[part], cuts[part + 1]):
            if not p_live[k] & _LIVE:  # (the flags of :func:`_pair_forces`: p_fn = 0 there)
                continue
            fn = p_fn[k]
            f_el = fn - p_fd[k]  # (the normal force less its damping part)
            if fn <= 0.0 and not (moving and f_el > 0.0):
                continue  # (clipped, fn = 0: the damping cancels the normal force, not the moving-point term)
            i = pairs[k, 0]
            j = pairs[k, 1]
            a0 = elements[i, 0]
            a1 = elements[i, 1]
            b0 = elements[j, 0]
            b1 = elements[j, 1]
            if fn > 0.0:
                n_act += 1
                s = p_s[k]
                t = p_t[k]
                for d in range(3):
                    fd = fn * p_n[k, d] + p_ft[k, d]
                    out[a0, d] += (1.0 - s) * fd
                    out[a1, d] += s * fd
                    out[b0, d] -= (1.0 - t) * fd
                    out[b1, d] -= t * fd
            if moving and f_el != 0.0:
                _, _, g = _contact_point(x[a0, 0], x[a0, 1], x[a0, 2], x[a1, 0], x[a1, 1], x[a1, 2],
                                         x[b0, 0], x[b0, 1], x[b0, 2], x[b1, 0], x[b1, 1], x[b1, 2], True)
                cm = f_el * (p_n[k, 0] * (x[a1, 0] - x[a0, 0]) + p_n[k, 1] * (x[a1, 1] - x[a0, 1])
                             + p_n[k, 2] * (x[a1, 2] - x[a0, 2]))
                if cm != 0.0:
                    for d in range(3):
                        out[a0, d] += cm * g[d]
                        out[a1, d] += cm * g[3 + d]
                        out[b0, d] += cm * g[6 + d]
                        out[b1, d] += cm * g[9 + d]
        cnt[part] = n_act
    if n_t > 1:
        for n in prange(f.shape[0]):
            for d in range(3):
                acc = f[n, d]
                for q in range(n_t - 1):
                    acc += bufs[q, n, d]
                f[n, d] = acc
    return cnt.sum()


#: :func:`_scatter_forces` with its parts over numba threads: the same forces.
_scatter_forces_par = parallel_twin(_scatter_forces, "_scatter_forces_par")


@njit(cache=True)
def _power(f, v):
    """Sum over nodes of f . v."""
    p = 0.0
    for n in range(f.shape[0]):
        p += f[n, 0] * v[n, 0] + f[n, 1] * v[n, 1] + f[n, 2] * v[n, 2]
    return p


@njit(cache=True)
def _node_magnitudes(elements, pairs, p_fn, p_ft, p_s, p_t, n_nodes, out_fn, out_ft):
    """Per-node normal and friction force magnitudes [N] (each pair's force split by the weights)."""
    for k in range(pairs.shape[0]):
        fn = p_fn[k]
        if fn <= 0.0:
            continue
        ft = np.sqrt(p_ft[k, 0] ** 2 + p_ft[k, 1] ** 2 + p_ft[k, 2] ** 2)
        i = pairs[k, 0]
        j = pairs[k, 1]
        s = p_s[k]
        t = p_t[k]
        out_fn[elements[i, 0]] += (1.0 - s) * fn
        out_fn[elements[i, 1]] += s * fn
        out_fn[elements[j, 0]] += (1.0 - t) * fn
        out_fn[elements[j, 1]] += t * fn
        out_ft[elements[i, 0]] += (1.0 - s) * ft
        out_ft[elements[i, 1]] += s * ft
        out_ft[elements[j, 0]] += (1.0 - t) * ft
        out_ft[elements[j, 1]] += t * ft
