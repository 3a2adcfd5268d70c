"""Numba kernels of the node-to-chain contact (:class:`solver.node_contact.NodeChainContact`).

An *entry* is one node ``a`` and one partner fibre chain ``B``. Its gap is the distance of the
node's centre to the polyline of ``B`` minus both contact radii, found by a walk along ``B`` from
the entry's tracked element to the nearest point (a local minimum of the distance along the
chain). The distance to a polyline is continuous in all nodes, and its gradient at the nearest
point is the unit normal on ``a`` and minus the normal split ``(1 - t, t)`` over the partner
element's two nodes (the nearest point's own motion does no work: the distance is stationary
in ``t`` there, or ``t`` is clamped at a node), so the contact force is the exact gradient of
the potential ``sum_entries (w kn / 2) min(g, 0)^2`` and conservative.

All kernels take plain contiguous arrays and write into preallocated arrays; the class owns
validation and state. Entries are sorted by node, then chain.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange  # noqa: F401  (prange: serial range in the serial kernels)

from ._twin import parallel_twin
from .contact import _LB_TOL, _LIVE, _carry_history, _damped_normal, _no_history, _stick_spring_step

#: steps of the walk along the partner chain per entry and call (the nearest point moves by far
#: less than an element per step; a walk cut short goes on from there at the next step)
_MAX_WALK = 8


@njit(cache=True, inline="always")
def _carry_state(old_seg, old_ut, old_slip, old_off, p, new_seg, new_ut, new_slip, new_off, new_live, w):
    """Entry p's tracked element and friction history into entry w (``_LIVE`` where it holds any)."""
    new_seg[w] = old_seg[p]
    _carry_history(old_ut, old_slip, old_off, p, new_ut, new_slip, new_off, new_live, w)


@njit(cache=True)
def _build_entries(pairs, g_ref, elements, elem_chain, side_w, node_el):
    """Entries (node, partner chain) of the candidate element pairs.

    Each pair ``(i, j)`` proposes both nodes of ``i`` against the chain of ``j`` (where
    ``side_w[chain i, chain j] > 0``) and both nodes of ``j`` against the chain of ``i``. An
    entry keeps, of the pairs that propose it, the smallest gap at the build (``g0``: no point
    of a listed element of the chain is nearer the node than it) and that pair's partner element
    (the walk's seed; ties: the first pair). Built per element first (its partner chains), then
    per node from its elements (``node_el`` (N, 2), -1 where none): O(P), memory mostly in order.

    Returns
    -------
    node, chain, seed : (Q,) int64; g0 : (Q,) float64 [m]. Sorted by node, then chain.
    """
    n_p = pairs.shape[0]
    n_el = elements.shape[0]
    n_nodes = node_el.shape[0]
    # pair ends by element (counting sort; end 2k + side is pair k seen from pairs[k, side])
    e_start = np.zeros(n_el + 1, np.int64)
    for k in range(n_p):
        e_start[pairs[k, 0] + 1] += 1
        e_start[pairs[k, 1] + 1] += 1
    for e in range(n_el):
        e_start[e + 1] += e_start[e]
    ends = np.empty(2 * n_p, np.int64)
    pos = e_start[:-1].copy()
    for k in range(n_p):
        for side in range(2):
            e = pairs[k, side]
            ends[pos[e]] = 2 * k + side
            pos[e] += 1
    # per element: its partner chains, each with the smallest gap and its partner element
    slot = np.full(side_w.shape[0], -1, np.int64)
    g_start = np.zeros(n_el + 1, np.int64)
    g_chain = np.empty(2 * n_p, np.int64)
    g_seed = np.empty(2 * n_p, np.int64)
    g_gap = np.empty(2 * n_p)
    q = 0
    for e in range(n_el):
        ce = elem_chain[e]
        q0 = q
        for z in range(e_start[e], e_start[e + 1]):
            k = ends[z] >> 1
            o = pairs[k, 1 - (ends[z] & 1)]
            c = elem_chain[o]
            if side_w[ce, c] <= 0.0:
                continue
            y = slot[c]
            if y < 0:
                slot[c] = q
                g_chain[q] = c
                g_seed[q] = o
                g_gap[q] = g_ref[k]
                q += 1
            elif g_ref[k] < g_gap[y]:
                g_seed[y] = o
                g_gap[y] = g_ref[k]
        for y in range(q0, q):
            slot[g_chain[y]] = -1
        g_start[e + 1] = q
    # per node: the union of its elements' partner chains, sorted by chain
    u_node = np.empty(2 * q, np.int64)
    u_chain = np.empty(2 * q, np.int64)
    u_seed = np.empty(2 * q, np.int64)
    u_g = np.empty(2 * q)
    m = 0
    for a in range(n_nodes):
        m0 = m
        for side in range(2):
            e = node_el[a, side]
            if e < 0:
                continue
            for y in range(g_start[e], g_start[e + 1]):
                c = g_chain[y]
                z = slot[c]
                if z < 0:
                    slot[c] = m
                    u_node[m] = a
                    u_chain[m] = c
                    u_seed[m] = g_seed[y]
                    u_g[m] = g_gap[y]
                    m += 1
                elif g_gap[y] < u_g[z]:
                    u_seed[z] = g_seed[y]
                    u_g[z] = g_gap[y]
        for z in range(m0, m):
            slot[u_chain[z]] = -1
        for z in range(m0 + 1, m):  # insertion sort by chain (a few per node)
            c = u_chain[z]
            sd = u_seed[z]
            g = u_g[z]
            y = z - 1
            while y >= m0 and u_chain[y] > c:
                u_chain[y + 1] = u_chain[y]
                u_seed[y + 1] = u_seed[y]
                u_g[y + 1] = u_g[y]
                y -= 1
            u_chain[y + 1] = c
            u_seed[y + 1] = sd
            u_g[y + 1] = g
    return u_node[:m].copy(), u_chain[:m].copy(), u_seed[:m].copy(), u_g[:m].copy()


@njit(cache=True)
def _transfer_entries(old_node, old_chain, old_seg, old_ut, old_slip, old_off,
                      new_node, new_chain, new_seg, new_ut, new_slip, new_off, new_live):
    """Carry the tracked element and friction history of the entries kept by a rebuild.

    Both lists are sorted by (node, chain); an entry new to the list starts with no history
    (and its seed as tracked element). ``new_live`` gets ``_LIVE`` where history was carried.
    """
    p = 0
    n_old = old_node.shape[0]
    for q in range(new_node.shape[0]):
        a = new_node[q]
        c = new_chain[q]
        while p < n_old and (old_node[p] < a or (old_node[p] == a and old_chain[p] < c)):
            p += 1
        if p < n_old and old_node[p] == a and old_chain[p] == c:
            _carry_state(old_seg, old_ut, old_slip, old_off, p, new_seg, new_ut, new_slip, new_off, new_live, q)
        else:
            _no_history(new_ut, new_slip, new_off, new_live, q)


@njit(cache=True)
def _gather_rows(a, perm, out):
    """``out[i] = a[perm[i]]`` for (N, 3) node arrays: the model's nodes in the contact's order
    (``prange``: threads in ``_gather_rows_par``). 15 mm ring-spun yarn (288k nodes, a random
    order): 0.46 ms serial, 0.30 threaded, against 4.7 ms for ``np.take(a, perm, axis=0)``."""
    for i in prange(perm.shape[0]):
        p = perm[i]
        out[i, 0] = a[p, 0]
        out[i, 1] = a[p, 1]
        out[i, 2] = a[p, 2]


#: :func:`_gather_rows` over numba threads.
_gather_rows_par = parallel_twin(_gather_rows, "_gather_rows_par")


@njit(cache=True)
def _chain_rho(disp_el, elem_chain, out):
    """Largest element residual displacement per chain [m] (``out`` (n_chain,), overwritten): a
    bound on every point of the chain (an element's residual covers its points, not only its nodes)."""
    out[:] = 0.0
    for e in range(disp_el.shape[0]):
        c = elem_chain[e]
        if disp_el[e] > out[c]:
            out[c] = disp_el[e]


@njit(cache=True, inline="always")
def _prev_power_entry(q, elements, e_node, e_seg, v, e_fd, e_ft, e_n, e_t):
    """Power [W] of entry q's damping and friction forces of the last evaluation at velocities v."""
    fd = e_fd[q]
    ftx = e_ft[q, 0]
    fty = e_ft[q, 1]
    ftz = e_ft[q, 2]
    if fd == 0.0 and ftx == 0.0 and fty == 0.0 and ftz == 0.0:
        return 0.0, 0.0
    a = e_node[q]
    b0 = elements[e_seg[q], 0]
    b1 = elements[e_seg[q], 1]
    t = e_t[q]
    vx = v[a, 0] - (1.0 - t) * v[b0, 0] - t * v[b1, 0]
    vy = v[a, 1] - (1.0 - t) * v[b0, 1] - t * v[b1, 1]
    vz = v[a, 2] - (1.0 - t) * v[b0, 2] - t * v[b1, 2]
    return (fd * (e_n[q, 0] * vx + e_n[q, 1] * vy + e_n[q, 2] * vz), ftx * vx + fty * vy + ftz * vz)


@njit(cache=True)
def _pending_work_entries(elements, e_node, e_seg, v, e_fd, e_ft, e_n, e_t, dt):
    """Second half of the last step's damping and friction work [J] (before a rebuild drops it)."""
    e_d = 0.0
    e_f = 0.0
    for q in range(e_node.shape[0]):
        pd, pf = _prev_power_entry(q, elements, e_node, e_seg, v, e_fd, e_ft, e_n, e_t)
        e_d -= 0.5 * dt * pd
        e_f -= 0.5 * dt * pf
    return e_d, e_f


@njit(cache=True)
def _entry_forces(x, v, elements, nb_el, node_mass, node_chain, node_s, chain_r, s_lo, s_hi, excl,
                  e_node, e_chain, e_seg, e_g0, e_w, ut, slip, off,
                  kn, kt, zeta, mu_s, mu_k, dt,
                  e_fn, e_fd, e_ft, e_n, e_t, e_gap, e_live, node_disp, chain_rho, sigma):
    """Penalty normal force, contact damping and Coulomb friction of each entry (node, chain).

    Parameters
    ----------
    x, v : (N, 3) positions [m], velocities [m/s]; elements : (E, 2) int64.
    nb_el : (E, 2) int64 — the element of the same chain across each end node (-1: a chain end).
    node_mass : (N,) [kg]; node_chain : (N,) int64; node_s : (N,) arc coordinate along the chain
        [m]; chain_r : (C,) contact radius per chain [m]; s_lo, s_hi : (E,) arc span of each
        element [m]; excl : exclusion factor (a node does not touch elements of its own chain
        closer than ``excl (r + r)`` along it).
    e_node, e_chain : (Q,) the entries; e_seg : (Q,) tracked partner element (updated by the walk);
        e_g0 : (Q,) gap lower bound at the build [m]; e_w : (Q,) weight (side weight times the
        node's share of the median element length).
    ut : (Q, 3) stick spring [m], slip : (Q,) bool, off : (Q,) initial overclosure kept stress-free [m].
    kn, kt : normal and tangential stiffness [N/m] (times ``e_w`` per entry); zeta : damping ratio;
    mu_s, mu_k : static and kinetic friction; dt : step [s].
    e_fn, e_fd, e_ft, e_n, e_t, e_gap : (Q,) outputs — normal force (damping part ``e_fd``) [N],
        friction force on the node [N], unit normal from the chain to the node, the nearest
        point's parameter on ``e_seg``, gap [m] (a positive lower bound where skipped). On entry
        ``e_fd``, ``e_ft``, ``e_n``, ``e_t``, ``e_seg`` hold the last step's (the second half of its
        work is booked here, as in :func:`solver._kernels.contact._pair_forces`).
    e_live : (Q,) uint8 — ``_LIVE`` where the entry holds forces or history (updated).
    node_disp : (N,) residual displacements since the build [m]; chain_rho : (C,) the elements'
        largest per chain; sigma : the skin test map's lower Lipschitz bound. An entry with
        ``sigma (g0 + R) - R - rho_a - rho_B > 0`` is provably apart and skipped; ``rho_B`` is the
        chain's largest (``chain_rho``).

    Returns
    -------
    (elastic_J, damping_J, friction_J) : stored elastic energy and this step's dissipation.
    """
    n_q = e_node.shape[0]
    e_el = 0.0
    e_damp = 0.0
    e_fric = 0.0
    for q in prange(n_q):
        live = e_live[q] & _LIVE
        qe = 0.0
        qd = 0.0
        qf = 0.0
        if live and (e_fd[q] != 0.0 or e_ft[q, 0] != 0.0 or e_ft[q, 1] != 0.0 or e_ft[q, 2] != 0.0):
            pd, pf = _prev_power_entry(q, elements, e_node, e_seg, v, e_fd, e_ft, e_n, e_t)
            qd -= 0.5 * dt * pd
            qf -= 0.5 * dt * pf
        a = e_node[q]
        cb = e_chain[q]
        ra = chain_r[node_chain[a]]
        rr = ra + chain_r[cb]
        lb = sigma * (e_g0[q] + rr) - rr - node_disp[a] - chain_rho[cb]
        acts = False
        if lb > _LB_TOL * rr:
            e_gap[q] = lb
        else:
            # walk along the chain to the nearest point (a local minimum of the distance)
            own = node_chain[a] == cb
            sa = node_s[a]
            ex = excl * 2.0 * ra
            e = e_seg[q]
            came = -1
            t = 0.0
            for _ in range(_MAX_WALK):
                b0 = elements[e, 0]
                b1 = elements[e, 1]
                ux = x[b1, 0] - x[b0, 0]
                uy = x[b1, 1] - x[b0, 1]
                uz = x[b1, 2] - x[b0, 2]
                uu = ux * ux + uy * uy + uz * uz
                t = ((x[a, 0] - x[b0, 0]) * ux + (x[a, 1] - x[b0, 1]) * uy + (x[a, 2] - x[b0, 2]) * uz)
                t = t / uu if uu > 0.0 else 0.0
                nxt = -1
                if t <= 0.0:
                    t = 0.0
                    nxt = nb_el[e, 0]
                elif t >= 1.0:
                    t = 1.0
                    nxt = nb_el[e, 1]
                if nxt < 0 or nxt == came:
                    break
                if own and not (s_lo[nxt] - sa > ex or sa - s_hi[nxt] > ex):
                    break  # (its own chain: not into the excluded stretch round the node)
                came = e
                e = nxt
            e_seg[q] = e
            e_t[q] = t
            b0 = elements[e, 0]
            b1 = elements[e, 1]
            cx = x[a, 0] - ((1.0 - t) * x[b0, 0] + t * x[b1, 0])
            cy = x[a, 1] - ((1.0 - t) * x[b0, 1] + t * x[b1, 1])
            cz = x[a, 2] - ((1.0 - t) * x[b0, 2] + t * x[b1, 2])
            d = np.sqrt(cx * cx + cy * cy + cz * cz)
            gap = d - rr
            e_gap[q] = gap
            ge = gap - off[q]
            if ge < 0.0:
                acts = True
                if d > 1e-12 * rr:
                    nx = cx / d
                    ny = cy / d
                    nz = cz / d
                else:  # the node on the centreline: any normal of the element
                    ux = x[b1, 0] - x[b0, 0]
                    uy = x[b1, 1] - x[b0, 1]
                    uz = x[b1, 2] - x[b0, 2]
                    if abs(ux) < abs(uy):
                        nx, ny, nz = 0.0, -uz, uy
                    else:
                        nx, ny, nz = -uz, 0.0, ux
                    nn = np.sqrt(nx * nx + ny * ny + nz * nz)
                    nx /= nn
                    ny /= nn
                    nz /= nn
                e_n[q, 0] = nx
                e_n[q, 1] = ny
                e_n[q, 2] = nz
                kw = e_w[q] * kn
                ktw = e_w[q] * kt
                vx = v[a, 0] - ((1.0 - t) * v[b0, 0] + t * v[b1, 0])
                vy = v[a, 1] - ((1.0 - t) * v[b0, 1] + t * v[b1, 1])
                vz = v[a, 2] - ((1.0 - t) * v[b0, 2] + t * v[b1, 2])
                vn = vx * nx + vy * ny + vz * nz
                meff, fn, f_d = _damped_normal(-kw * ge, kw, zeta, node_mass[a],
                                               (1.0 - t) * node_mass[b0] + t * node_mass[b1], vn)
                e_fn[q] = fn
                e_fd[q] = f_d
                qe += 0.5 * kw * ge * ge
                qd -= 0.5 * f_d * vn * dt
                vtx = vx - vn * nx
                vty = vy - vn * ny
                vtz = vz - vn * nz
                ftx, fty, ftz, ux, uy, uz, sl, qf1, e_t_new = _stick_spring_step(
                    ut[q, 0], ut[q, 1], ut[q, 2], nx, ny, nz, vtx, vty, vtz, ktw, zeta, meff,
                    (mu_k if slip[q] else mu_s) * fn, mu_s > 0.0 or mu_k > 0.0, dt)
                slip[q] = sl
                qf += qf1
                qe += e_t_new
                ut[q, 0] = ux
                ut[q, 1] = uy
                ut[q, 2] = uz
                e_ft[q, 0] = ftx
                e_ft[q, 1] = fty
                e_ft[q, 2] = ftz
                e_live[q] = _LIVE
        if not acts and live:  # apart: the stick spring is released (its energy dissipated)
            qf += 0.5 * e_w[q] * kt * (ut[q, 0] ** 2 + ut[q, 1] ** 2 + ut[q, 2] ** 2)
            ut[q, 0] = 0.0
            ut[q, 1] = 0.0
            ut[q, 2] = 0.0
            slip[q] = False
            e_fn[q] = 0.0
            e_fd[q] = 0.0
            e_ft[q, 0] = 0.0
            e_ft[q, 1] = 0.0
            e_ft[q, 2] = 0.0
            e_live[q] = 0
        e_el += qe
        e_damp += qd
        e_fric += qf
    return e_el, e_damp, e_fric


#: :func:`_entry_forces` over numba threads (``prange``): the same forces.
_entry_forces_par = parallel_twin(_entry_forces, "_entry_forces_par")


@njit(cache=True)
def _scatter_entries(elements, e_node, e_seg, e_t, e_fn, e_n, e_ft, e_live, node_map, cuts, f, bufs):
    """Add the entries' forces to the nodes; returns the number of entries with a normal force.

    ``node_map`` (N,) int64: the row of ``f`` (and ``bufs``) of each of the entries' nodes (the
    model's node of each of the contact's, see :func:`solver.node_contact._slab_order`).

    Entries ``cuts[p] <= q < cuts[p + 1]`` of part p > 0 add into ``bufs[p - 1]`` (zeroed here),
    part 0 into ``f``; then the buffers are added node by node: the same forces bit for bit
    serial or over threads (``_scatter_entries_par``) for the same ``cuts``.
    """
    n_t = cuts.shape[0] - 1
    cnt = np.zeros(max(n_t, 1), np.int64)
    for part in prange(n_t):
        out = f if part == 0 else bufs[part - 1]
        if part > 0:
            out[:] = 0.0
        n_act = 0
        for q in range(cuts[part], cuts[part + 1]):
            if not e_live[q] & _LIVE:
                continue
            fn = e_fn[q]
            ftx = e_ft[q, 0]
            fty = e_ft[q, 1]
            ftz = e_ft[q, 2]
            if fn <= 0.0 and ftx == 0.0 and fty == 0.0 and ftz == 0.0:
                continue
            if fn > 0.0:
                n_act += 1
            a = node_map[e_node[q]]
            b0 = node_map[elements[e_seg[q], 0]]
            b1 = node_map[elements[e_seg[q], 1]]
            t = e_t[q]
            for d in range(3):
                fd = fn * e_n[q, d] + e_ft[q, d]
                out[a, d] += fd
                out[b0, d] -= (1.0 - t) * fd
                out[b1, d] -= t * fd
        cnt[part] = n_act
    if n_t > 1:
        for n in prange(f.shape[0]):
            for d in range(3):
                acc = 0.0
                for p in range(n_t - 1):
                    acc += bufs[p, n, d]
                f[n, d] += acc
    return cnt.sum()


#: :func:`_scatter_entries` with its parts over numba threads.
_scatter_entries_par = parallel_twin(_scatter_entries, "_scatter_entries_par")


@njit(cache=True)
def _entry_magnitudes(elements, e_node, e_seg, e_t, e_fn, e_ft, out_fn, out_ft):
    """Per-node normal and friction force magnitudes [N] (on the node, and split (1 - t, t) over
    the partner element's nodes)."""
    for q in range(e_node.shape[0]):
        fn = e_fn[q]
        if fn <= 0.0:
            continue
        ft = np.sqrt(e_ft[q, 0] ** 2 + e_ft[q, 1] ** 2 + e_ft[q, 2] ** 2)
        a = e_node[q]
        b0 = elements[e_seg[q], 0]
        b1 = elements[e_seg[q], 1]
        t = e_t[q]
        out_fn[a] += fn
        out_ft[a] += ft
        out_fn[b0] += (1.0 - t) * fn
        out_fn[b1] += t * fn
        out_ft[b0] += (1.0 - t) * ft
        out_ft[b1] += t * ft


@njit(cache=True)
def _affected_nodes(affected, elements, node_el):
    """The nodes of the ``affected`` elements (those whose pairs changed) (N,) bool, and the
    elements of those nodes (E,) bool: the pairs an affected node's entries come from all have
    one of these elements."""
    n_nodes = node_el.shape[0]
    node_aff = np.zeros(n_nodes, np.bool_)
    for e in range(elements.shape[0]):
        if affected[e]:
            node_aff[elements[e, 0]] = True
            node_aff[elements[e, 1]] = True
    touch = np.zeros(elements.shape[0], np.bool_)
    for a in range(n_nodes):
        if node_aff[a]:
            for side in range(2):
                e = node_el[a, side]
                if e >= 0:
                    touch[e] = True
    return node_aff, touch


@njit(cache=True)
def _pairs_touching(pairs, touch):
    """The pairs (rows of ``pairs``) with an element marked in ``touch``: (S, 2), in order."""
    n = 0
    for k in range(pairs.shape[0]):
        if touch[pairs[k, 0]] or touch[pairs[k, 1]]:
            n += 1
    out = np.empty((n, 2), np.int64)
    m = 0
    for k in range(pairs.shape[0]):
        if touch[pairs[k, 0]] or touch[pairs[k, 1]]:
            out[m, 0] = pairs[k, 0]
            out[m, 1] = pairs[k, 1]
            m += 1
    return out


@njit(cache=True)
def _splice_entries(old_node, old_chain, old_seg, old_g0, old_w, old_ut, old_slip, old_off,
                    sub_node, sub_chain, sub_seed, sub_g0, node_aff,
                    node_chain, chain_r, node_disp, chain_rho, sigma, side_w, node_len, l_med,
                    new_node, new_chain, new_seg, new_g0, new_w, new_ut, new_slip, new_off, new_live):
    """The entries after a partial rebuild: the old entries of the nodes not affected (state
    kept, the gap bound ``g0`` moved to the build at ``x``: ``sigma (g0 + R) - R - rho_a -
    rho_B`` as in :func:`_entry_forces`) merged in (node, chain) order with the entries built
    again for the affected nodes (``sub_*``, from :func:`_build_entries` on the pairs those come
    from; entries of other nodes in it are passed over), which take the tracked element and
    friction history of an old entry of the same node and chain (as :func:`_transfer_entries`).
    ``new_*`` are sized by the caller (the kept old entries plus the affected nodes' new ones);
    ``new_live`` gets ``_LIVE`` where history is held. Returns the number written.
    """
    n_old = old_node.shape[0]
    n_sub = sub_node.shape[0]
    big = node_aff.shape[0]
    p = 0
    r = 0
    w = 0
    while True:
        while r < n_sub and not node_aff[sub_node[r]]:
            r += 1
        a_o = old_node[p] if p < n_old else big
        a_s = sub_node[r] if r < n_sub else big
        if a_o == big and a_s == big:
            break
        if a_o < a_s:
            if not node_aff[a_o]:
                c = old_chain[p]
                rr = chain_r[node_chain[a_o]] + chain_r[c]
                new_node[w] = a_o
                new_chain[w] = c
                new_g0[w] = sigma * (old_g0[p] + rr) - rr - node_disp[a_o] - chain_rho[c]
                new_w[w] = old_w[p]
                _carry_state(old_seg, old_ut, old_slip, old_off, p, new_seg, new_ut, new_slip, new_off, new_live, w)
                w += 1
            p += 1  # (an affected node without new entries loses its old ones)
            continue
        a = a_s
        p_end = p
        while p_end < n_old and old_node[p_end] == a:
            p_end += 1
        q = p
        while r < n_sub and sub_node[r] == a:
            c = sub_chain[r]
            while q < p_end and old_chain[q] < c:
                q += 1
            new_node[w] = a
            new_chain[w] = c
            new_g0[w] = sub_g0[r]
            new_w[w] = side_w[node_chain[a], c] * (node_len[a] / l_med)
            if q < p_end and old_chain[q] == c:
                _carry_state(old_seg, old_ut, old_slip, old_off, q, new_seg, new_ut, new_slip, new_off, new_live, w)
            else:
                new_seg[w] = sub_seed[r]
                _no_history(new_ut, new_slip, new_off, new_live, w)
            w += 1
            r += 1
        p = max(p, p_end)
    return w

