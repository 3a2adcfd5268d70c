"""Numba kernels of the contact broad phase: the Verlet list of segment pairs, serial or over threads.

Cost
----
``_build_pairs_gaps`` — spatial hashing of inflated segment bounding boxes into a grid (cells
half the extent along each axis that all but 0.5 % of the boxes stay within), a counting sort by
cell, a 5 x 5 x 5-cell search for partners later in cell order and a counting sort of the pairs
on their first element (an insertion sort of each element's few partners): O(E + P + cells),
never all-pairs, no comparison sort. Run only when the relative skin test fails (Verlet list;
``solver._kernels.contact_skin._affine_skin_test``). Before (a449530), on the ring-spun yarn at 3 mm
(57,537 elements, 460,384 pairs; serial): boxes 1.5, cell sort 3.5, search 95, pair sort 13 ms.

What the search reads per candidate is copied once into arrays in cell order (box, end points,
radius, arc range, nodes, fibre), contiguous with its cell neighbours'. Boxes that overlap are
tested against the Euclidean distance of the two segment boxes before the closest points (a
lower bound of the segment distance: 17 -> 12 closest-point evaluations per element on the
ring-spun yarn, 8 of them pairs). The few elements whose box exceeds the sizing extent on some
axis (a transverse element among axial ones) search all cells within half their own plus half
the largest extent and own their pairs, so one of them no longer enlarges every cell. Together
1.1x (3 mm) and 1.1x (15 mm) faster than before; the list, its order and the gaps are the same
bit for bit. Tried and dropped: searching in element order (partners of higher index: the list
would come out sorted) was slower (129 against 89 ms: twice the candidates, and the index test
is a coin toss for the branch predictor); a two-pass pair sort (by buckets of 512 first elements,
then by element) was slower than the direct counting sort (98 against 77 ms at 15 mm); cells of
a third of the extent (reach 3) or the full extent (reach 1) gave no gain. The search writes
into fixed arrays (growing an array inside it made it ~2x slower).

Threads (``parallel=True``): the elements in cell order are cut into chunks searched over numba
threads, each into its own slice of the output (a chunk that overflows is searched again with
twice the room), and the pairs are sorted by ranges of first elements, one per thread; the list
is the same as the serial one, element for element and bit for bit. The partial rebuild's
search from the hot elements (``_hot_pairs_gaps``) runs the same way over chunks of the hot
elements (15 mm ring-spun yarn, 12-20k hot elements of 288k: 114.6 -> 73.9 ms). Measured times:
``benchmarks/bench_contact.py --tables R``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange, types
from numba.extending import overload

from ct2fibre._shared._segment_kernels import PARALLEL_SIN2 as _PARALLEL_SIN2
from ct2fibre._shared._segment_kernels import segment_closest_params as _closest_params

from ._twin import parallel_twin

#: share of elements whose boxes may exceed the extent the cells are sized from (searched apart)
_OVERSIZE_FRAC = 0.005
#: relative margin of the box-distance filter (round-off of the boxes and of the closest points)
_BOX_TOL = 1e-9


def _per_element(skin, n):
    """``skin`` [m] as an (n,) array: a scalar (one skin for all) broadcast, an array as it is."""
    return np.broadcast_to(np.asarray(skin, np.float64), (n,))


@overload(_per_element)
def _per_element_nb(skin, n):
    if isinstance(skin, types.Array):
        return lambda skin, n: skin
    return lambda skin, n: np.full(n, np.float64(skin))


@njit(cache=True)
def _element_boxes(x, elements, radius, skin, lo, hi):
    """Segment boxes inflated by ``radius + skin / 2`` into ``lo``, ``hi`` (E, 3) [m] (``skin``
    [m] one for all or (E,) per element).

    Returns the largest inflated extent per axis (3,) [m] and the largest coordinate
    magnitude [m] (the scale of the round-off).
    """
    h = np.zeros(3)
    x_abs = 0.0
    skin_el = _per_element(skin, elements.shape[0])
    for e in range(elements.shape[0]):
        a0 = elements[e, 0]
        a1 = elements[e, 1]
        inf = radius[e] + 0.5 * skin_el[e]
        for d in range(3):
            l = min(x[a0, d], x[a1, d]) - inf
            u = max(x[a0, d], x[a1, d]) + inf
            lo[e, d] = l
            hi[e, d] = u
            h[d] = max(h[d], u - l)
            x_abs = max(x_abs, abs(l), abs(u))
    return h, x_abs


@njit(cache=True)
def _extent_quantile(lo, hi, h_max, frac):
    """Per axis, a box extent [m] that all but about ``frac`` of the elements stay within.

    The upper edge of the histogram bin (1024 bins up to the largest extent ``h_max``) in which
    the count of larger extents drops to ``frac · E`` or below; at most ``h_max``.
    """
    n_el = lo.shape[0]
    n_bin = 1024
    out = h_max.copy()
    hist = np.zeros(n_bin + 1, np.int64)
    for d in range(3):
        if h_max[d] <= 0.0:
            continue
        hist[:] = 0
        w = h_max[d] / n_bin
        for e in range(n_el):
            hist[min(np.int64((hi[e, d] - lo[e, d]) / w), n_bin)] += 1
        above = n_el
        for b in range(n_bin + 1):
            above -= hist[b]
            if above <= frac * n_el:
                out[d] = min((b + 1) * w, h_max[d])
                break
    return out


@njit(cache=True)
def _cell_grid(lo, hi, h, reach):
    """Grid of the box centres: origin ``gmin`` (3,), cell size ``cs`` (3,) [m], ``dims`` (3,) int64.

    Cells are ``h / reach`` (boxes of extents up to ``h`` that overlap have centres at most ``h``
    apart: at most ``reach`` cells), ``reach`` cells of margin on each side; enlarged while the
    dense table of cell starts would exceed ~8 entries per element (a sparse, spread-out model;
    still exact).
    """
    n_el = lo.shape[0]
    gmin = np.full(3, np.inf)
    gmax = np.full(3, -np.inf)
    for e in range(n_el):
        for d in range(3):
            c = 0.5 * (lo[e, d] + hi[e, d])
            gmin[d] = min(gmin[d], c)
            gmax[d] = max(gmax[d], c)
    cs = np.empty(3)
    for d in range(3):
        cs[d] = h[d] / reach * (1.0 + 1e-9)  # (round-off: centres h apart stay within reach cells)
    dims = np.empty(3, np.int64)
    while True:
        n_cells = 1
        for d in range(3):
            dims[d] = np.int64((gmax[d] - gmin[d]) / cs[d]) + 2 * reach + 1
            n_cells *= dims[d]
        if n_cells <= 8 * n_el + 4096:
            break
        for d in range(3):
            cs[d] *= 1.5
    return gmin, cs, dims


@njit(cache=True)
def _gather_cells(q_lo, q_hi, x, elements, radius, elem_fibre, elem_s_lo, elem_s_hi, lo, hi, h, order, sbox, sseg,
                  sint, skin_el):
    """The search's data of sorted positions ``q_lo <= q < q_hi`` (element ``order[q]``), see
    :func:`_sort_into_cells` (gathered in sorted order: sequential writes, faster than scattered)."""
    for q in range(q_lo, q_hi):
        e = order[q]
        a0 = elements[e, 0]
        a1 = elements[e, 1]
        for d in range(3):
            sbox[q, d] = lo[e, d]
            sbox[q, 3 + d] = hi[e, d]
            sseg[q, d] = x[a0, d]
            sseg[q, 3 + d] = x[a1, d]
        sseg[q, 6] = radius[e]
        sseg[q, 7] = elem_s_lo[e]
        sseg[q, 8] = elem_s_hi[e]
        sseg[q, 9] = skin_el[e]
        sint[q, 0] = a0
        sint[q, 1] = a1
        sint[q, 2] = elem_fibre[e]
        sint[q, 3] = e
        sint[q, 4] = 0
        for d in range(3):
            if hi[e, d] - lo[e, d] > h[d]:
                sint[q, 4] = 1


@njit(cache=True, parallel=True)
def _gather_cells_par(x, elements, radius, elem_fibre, elem_s_lo, elem_s_hi, lo, hi, h, order, sbox, sseg, sint,
                      skin_el):
    """:func:`_gather_cells` of all positions over numba threads (64 chunks)."""
    n_el = order.shape[0]
    for c in prange(64):
        _gather_cells((c * n_el) // 64, ((c + 1) * n_el) // 64, x, elements, radius, elem_fibre, elem_s_lo, elem_s_hi,
                      lo, hi, h, order, sbox, sseg, sint, skin_el)


@njit(cache=True)
def _sort_into_cells(x, elements, radius, elem_fibre, elem_s_lo, elem_s_hi, lo, hi, gmin, cs, dims, reach, h, skin,
                     parallel=False):
    """Counting sort of the elements by cell, and the search's data in that order (gathered over
    numba threads if ``parallel``).

    Returns
    -------
    keys : (E,) cell of each element; start : (cells + 1,) first sorted position of each cell;
    sbox : (E, 6) boxes (lo, hi) in sorted order;
    sseg : (E, 10) end points (x0, y0, z0, x1, y1, z1), radius, arc range (s_lo, s_hi) and skin
        (``skin`` [m], one for all or (E,) per element) in sorted order;
    sint : (E, 5) int64 nodes (2), fibre, element index and 1 if the box is oversize (an extent
        above ``h``) in sorted order.
    """
    n_el = elements.shape[0]
    n_cells = dims[0] * dims[1] * dims[2]
    keys = np.empty(n_el, np.int64)
    start = np.zeros(n_cells + 1, np.int64)
    for e in range(n_el):
        c0 = np.int64((0.5 * (lo[e, 0] + hi[e, 0]) - gmin[0]) / cs[0]) + reach
        c1 = np.int64((0.5 * (lo[e, 1] + hi[e, 1]) - gmin[1]) / cs[1]) + reach
        c2 = np.int64((0.5 * (lo[e, 2] + hi[e, 2]) - gmin[2]) / cs[2]) + reach
        k = c0 + dims[0] * (c1 + dims[1] * c2)
        keys[e] = k
        start[k + 1] += 1
    for k in range(n_cells):
        start[k + 1] += start[k]
    fill = start[:-1].copy()
    order = np.empty(n_el, np.int64)
    for e in range(n_el):  # counting sort by cell; element order within a cell
        order[fill[keys[e]]] = e
        fill[keys[e]] += 1
    sbox = np.empty((n_el, 6))
    sseg = np.empty((n_el, 10))
    sint = np.empty((n_el, 5), np.int64)
    skin_el = _per_element(skin, n_el)
    if parallel:
        _gather_cells_par(x, elements, radius, elem_fibre, elem_s_lo, elem_s_hi, lo, hi, h, order, sbox, sseg, sint,
                          skin_el)
    else:
        _gather_cells(0, n_el, x, elements, radius, elem_fibre, elem_s_lo, elem_s_hi, lo, hi, h, order, sbox, sseg,
                      sint, skin_el)
    return keys, start, sbox, sseg, sint


@njit(cache=True)
def _scan_range(q_lo, q_hi, exclusion_factor, box_tol, reach, dims, cs, h_max, keys, start, sbox, sseg, sint,
                pa, pb, pg, base, cap, hot_pos=np.empty(0, np.int64), hot=np.empty(0, np.bool_)):
    """Pairs of the elements at sorted positions ``q_lo <= ii < q_hi`` (with partners later in that
    order, or any partner for an oversize element).

    Each unordered pair whose surfaces are at most ``(s_i + s_j) / 2`` apart (the elements' skins,
    ``sseg[:, 9]``) is found once and written as
    (lower, higher element) with its gap lower bound (as ``solver._kernels.contact._pair_gaps``)
    into ``pa``, ``pb``, ``pg`` from ``base`` on, at most ``cap``: a pair of two normal elements
    from the one earlier in cell order (``reach`` cells around it cover every partner), a pair
    with an oversize element (a box extent above the cell sizing, ``sint[:, 4]``) from the
    oversize one (or the earlier of two), which looks at all cells within its own half extent
    plus half the largest (``h_max``). Returns the number written, or -1 if they do not fit.

    With ``hot_pos`` (non-empty) the search runs from the sorted positions ``hot_pos[q_lo:q_hi]``
    only (a partial rebuild): each finds its pairs with every partner, earlier or later in cell
    order, except a normal partner also in ``hot`` (flags per sorted position) and earlier, which
    finds the pair itself; every oversize element must be in ``hot`` (it finds its pairs).
    """
    n = 0
    partial = hot_pos.shape[0] > 0
    par_tol = np.sqrt(_PARALLEL_SIN2)
    d0 = dims[0]
    d01 = dims[0] * dims[1]
    for idx in range(q_lo, q_hi):
        ii = hot_pos[idx] if partial else idx
        ei = sint[ii, 3]
        k0 = keys[ei]
        c0 = k0 % d0
        c1 = (k0 // d0) % dims[1]
        c2 = k0 // d01
        alx = sbox[ii, 0]
        aly = sbox[ii, 1]
        alz = sbox[ii, 2]
        ahx = sbox[ii, 3]
        ahy = sbox[ii, 4]
        ahz = sbox[ii, 5]
        ri = sseg[ii, 6]
        sli = sseg[ii, 7]
        shi = sseg[ii, 8]
        ski = sseg[ii, 9]
        i0 = sint[ii, 0]
        i1 = sint[ii, 1]
        fi = sint[ii, 2]
        big = sint[ii, 4] != 0
        if big:  # partners' centres within (own extent + largest extent) / 2 per axis
            rx = min(np.int64(0.5 * (ahx - alx + h_max[0]) / cs[0]) + 1, d0)
            ry = min(np.int64(0.5 * (ahy - aly + h_max[1]) / cs[1]) + 1, dims[1])
            rz = min(np.int64(0.5 * (ahz - alz + h_max[2]) / cs[2]) + 1, dims[2])
            q_first = 0
        else:
            rx = reach
            ry = reach
            rz = reach
            q_first = 0 if partial else ii + 1  # each pair once: the partner later in cell order
        for dz in range(max(-rz, -c2), min(rz, dims[2] - 1 - c2) + 1):
            for dy in range(max(-ry, -c1), min(ry, dims[1] - 1 - c1) + 1):
                row = (c1 + dy) * d0 + (c2 + dz) * d01
                # the cells c0 - rx .. c0 + rx of this row are contiguous in the table
                for q in range(max(start[row + max(c0 - rx, 0)], q_first), start[row + min(c0 + rx, d0 - 1) + 1]):
                    gx = max(alx - sbox[q, 3], sbox[q, 0] - ahx)
                    gy = max(aly - sbox[q, 4], sbox[q, 1] - ahy)
                    gz = max(alz - sbox[q, 5], sbox[q, 2] - ahz)
                    if gx > 0.0 or gy > 0.0 or gz > 0.0:
                        continue  # inflated boxes apart
                    if sint[q, 4] != 0 and (not big or q < ii):
                        continue  # an oversize partner finds this pair (or found it: the earlier of two)
                    if partial and (q == ii or (not big and sint[q, 4] == 0 and hot[q] and q < ii)):
                        continue  # itself; a hot normal partner earlier in order finds the pair
                    rq = sseg[q, 6]
                    # Euclidean distance of the segments' own boxes (a lower bound of their distance;
                    # per axis the inflated boxes' gap plus both inflations r + s / 2)
                    sk = 0.5 * (ski + sseg[q, 9])
                    lim = ri + rq + sk
                    ux = max(gx + lim, 0.0)
                    uy = max(gy + lim, 0.0)
                    uz = max(gz + lim, 0.0)
                    lim2 = lim * (1.0 + _BOX_TOL) + box_tol
                    if ux * ux + uy * uy + uz * uz > lim2 * lim2:
                        continue  # farther apart than the skin
                    q0 = sint[q, 0]
                    q1 = sint[q, 1]
                    if i0 == q0 or i0 == q1 or i1 == q0 or i1 == q1:
                        continue  # sharing a node (as contact._excluded)
                    if fi == sint[q, 2] and (max(sli, sseg[q, 7]) - min(shi, sseg[q, 8])
                                             < exclusion_factor * (ri + rq)):
                        continue  # close along one fibre (as contact._excluded)
                    # the arithmetic in the order (lower element a, higher b): the same bits either way
                    eq = sint[q, 3]
                    ia = ii if ei < eq else q
                    ib = q if ei < eq else ii
                    p0x = sseg[ia, 0]
                    p0y = sseg[ia, 1]
                    p0z = sseg[ia, 2]
                    p1x = sseg[ia, 3]
                    p1y = sseg[ia, 4]
                    p1z = sseg[ia, 5]
                    q0x = sseg[ib, 0]
                    q0y = sseg[ib, 1]
                    q0z = sseg[ib, 2]
                    q1x = sseg[ib, 3]
                    q1y = sseg[ib, 4]
                    q1z = sseg[ib, 5]
                    sa, tb = _closest_params(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z)
                    ex = (p0x + sa * (p1x - p0x)) - (q0x + tb * (q1x - q0x))
                    ey = (p0y + sa * (p1y - p0y)) - (q0y + tb * (q1y - q0y))
                    ez = (p0z + sa * (p1z - p0z)) - (q0z + tb * (q1z - q0z))
                    g = np.sqrt(ex * ex + ey * ey + ez * ez) - sseg[ia, 6] - sseg[ib, 6]
                    if g > sk:
                        continue  # surfaces farther apart than the skin (as contact._surface_distance)
                    # nearly parallel: a lower bound (as contact._pair_gaps)
                    ux = p1x - p0x
                    uy = p1y - p0y
                    uz = p1z - p0z
                    wx = q1x - q0x
                    wy = q1y - q0y
                    wz = q1z - q0z
                    aa = ux * ux + uy * uy + uz * uz
                    ee = wx * wx + wy * wy + wz * wz
                    bb = ux * wx + uy * wy + uz * wz
                    if aa * ee - bb * bb <= _PARALLEL_SIN2 * aa * ee:
                        g -= par_tol * (np.sqrt(aa) + np.sqrt(ee))
                    if n == cap:
                        return -1  # full (no array reassignment in this loop: it slowed it ~2x)
                    pa[base + n] = min(ei, eq)
                    pb[base + n] = max(ei, eq)
                    pg[base + n] = g
                    n += 1
    return n


@njit(cache=True)
def _scan_chunks(bounds, todo, exclusion_factor, box_tol, reach, dims, cs, h_max, keys, start, sbox, sseg,
                 sint, pa, pb, pg, chunk_base, chunk_cap, chunk_n, hot_pos, hot):
    """:func:`_scan_range` of each chunk ``c`` with ``todo[c]`` (positions ``bounds[c]`` to
    ``bounds[c + 1]``: sorted positions, or indices into ``hot_pos`` when it is not empty; output
    slice ``chunk_base[c]``, ``chunk_cap[c]``) into ``chunk_n[c]``
    (``prange``: serial here, over threads in ``_scan_chunks_par``)."""
    for c in prange(bounds.shape[0] - 1):
        if todo[c]:
            chunk_n[c] = _scan_range(bounds[c], bounds[c + 1], exclusion_factor, box_tol, reach, dims, cs,
                                     h_max, keys, start, sbox, sseg, sint, pa, pb, pg, chunk_base[c], chunk_cap[c],
                                     hot_pos, hot)


#: :func:`_scan_chunks` over numba threads.
_scan_chunks_par = parallel_twin(_scan_chunks, "_scan_chunks_par")


@njit(cache=True)
def _count_part(a_lo, a_hi, chunk_base, chunk_n, pa, count):
    """Pairs per first element ``a_lo <= a < a_hi`` into ``count[a]``; returns their total."""
    tot = 0
    for a in range(a_lo, a_hi):
        count[a] = 0
    for c in range(chunk_n.shape[0]):
        for k in range(chunk_base[c], chunk_base[c] + chunk_n[c]):
            a = pa[k]
            if a >= a_lo and a < a_hi:
                count[a] += 1
                tot += 1
    return tot


@njit(cache=True)
def _place_part(a_lo, a_hi, p0, chunk_base, chunk_n, pa, pb, pg, count, res, gaps):
    """The pairs with first element ``a_lo <= a < a_hi`` into ``res``, ``gaps`` from ``p0`` on, in
    lexicographic order: counting sort on the first element (list order kept), insertion sort of
    each element's few partners."""
    p = p0
    for a in range(a_lo, a_hi):  # count -> first position of each element's pairs
        m = count[a]
        count[a] = p
        p += m
    for c in range(chunk_n.shape[0]):
        for k in range(chunk_base[c], chunk_base[c] + chunk_n[c]):
            a = pa[k]
            if a >= a_lo and a < a_hi:
                r = count[a]
                count[a] += 1
                res[r, 0] = a
                res[r, 1] = pb[k]
                gaps[r] = pg[k]
    p = p0
    for a in range(a_lo, a_hi):  # count[a] is now the end of a's pairs
        for r in range(p + 1, count[a]):
            bj = res[r, 1]
            gj = gaps[r]
            s = r - 1
            while s >= p and res[s, 1] > bj:
                res[s + 1, 1] = res[s, 1]
                gaps[s + 1] = gaps[s]
                s -= 1
            res[s + 1, 1] = bj
            gaps[s + 1] = gj
        p = count[a]


@njit(cache=True)
def _sort_pairs(parts, chunk_base, chunk_n, pa, pb, pg, n_el):
    """The chunks' pairs in lexicographic order, one range of first elements per part
    (``prange``: serial here, over threads in ``_sort_pairs_par``, the same result):
    ``(res (P, 2), gaps (P,))``."""
    count = np.empty(n_el, np.int64)
    n_t = parts.shape[0] - 1
    tot_t = np.zeros(n_t, np.int64)
    for t in prange(n_t):
        tot_t[t] = _count_part(parts[t], parts[t + 1], chunk_base, chunk_n, pa, count)
    tot = np.zeros(n_t + 1, np.int64)
    for t in range(n_t):
        tot[t + 1] = tot[t] + tot_t[t]
    res = np.empty((tot[-1], 2), np.int64)
    gaps = np.empty(tot[-1])
    for t in prange(n_t):
        _place_part(parts[t], parts[t + 1], tot[t], chunk_base, chunk_n, pa, pb, pg, count, res, gaps)
    return res, gaps


#: :func:`_sort_pairs` over numba threads.
_sort_pairs_par = parallel_twin(_sort_pairs, "_sort_pairs_par")


@njit(cache=True)
def _scan_all(n_items, n_chunks, cap_per_el, parallel, exclusion_factor, box_tol, reach, dims, cs, h_max, keys,
              start, sbox, sseg, sint, hot_pos, hot):
    """:func:`_scan_range` over ``n_items`` positions (sorted positions, or the ``hot_pos`` of a
    partial build) cut into ``n_chunks`` chunks, each into its own slice of the output with room
    for ``cap_per_el`` pairs per position; a chunk that overflows is searched again with twice the
    room. ``parallel``: the chunks over numba threads. Returns ``(chunk_base, chunk_n, pa, pb, pg)``
    for :func:`_sorted_pairs`."""
    nc = max(1, min(n_chunks, n_items))
    bounds = np.empty(nc + 1, np.int64)
    for c in range(nc + 1):
        bounds[c] = (c * n_items) // nc
    chunk_cap = np.empty(nc, np.int64)
    for c in range(nc):
        chunk_cap[c] = cap_per_el * (bounds[c + 1] - bounds[c]) + 16
    chunk_base = np.zeros(nc + 1, np.int64)
    for c in range(nc):
        chunk_base[c + 1] = chunk_base[c] + chunk_cap[c]
    chunk_n = np.zeros(nc, np.int64)
    todo = np.ones(nc, np.bool_)
    pa = np.empty(chunk_base[nc], np.int64)
    pb = np.empty(chunk_base[nc], np.int64)
    pg = np.empty(chunk_base[nc])
    while True:
        if parallel:
            _scan_chunks_par(bounds, todo, exclusion_factor, box_tol, reach, dims, cs, h_max, keys, start,
                             sbox, sseg, sint, pa, pb, pg, chunk_base, chunk_cap, chunk_n, hot_pos, hot)
        else:
            _scan_chunks(bounds, todo, exclusion_factor, box_tol, reach, dims, cs, h_max, keys, start, sbox,
                         sseg, sint, pa, pb, pg, chunk_base, chunk_cap, chunk_n, hot_pos, hot)
        n_fail = 0
        for c in range(nc):
            todo[c] = chunk_n[c] < 0
            n_fail += todo[c]
        if n_fail == 0:
            return chunk_base, chunk_n, pa, pb, pg
        # the chunks that overflowed get twice the room and are searched again; the others' pairs move
        new_cap = chunk_cap.copy()
        new_base = np.zeros(nc + 1, np.int64)
        for c in range(nc):
            if todo[c]:
                new_cap[c] *= 2
            new_base[c + 1] = new_base[c] + new_cap[c]
        na = np.empty(new_base[nc], np.int64)
        nb = np.empty(new_base[nc], np.int64)
        ng = np.empty(new_base[nc])
        for c in range(nc):
            if not todo[c]:
                m = chunk_n[c]
                na[new_base[c]:new_base[c] + m] = pa[chunk_base[c]:chunk_base[c] + m]
                nb[new_base[c]:new_base[c] + m] = pb[chunk_base[c]:chunk_base[c] + m]
                ng[new_base[c]:new_base[c] + m] = pg[chunk_base[c]:chunk_base[c] + m]
        pa = na
        pb = nb
        pg = ng
        chunk_cap = new_cap
        chunk_base = new_base


@njit(cache=True)
def _sorted_pairs(chunk_base, chunk_n, pa, pb, pg, n_el, n_parts, parallel):
    """The chunks' pairs of :func:`_scan_all` in lexicographic order (:func:`_sort_pairs`; with
    ``parallel``, ``n_parts`` ranges of first elements over threads): ``(pairs (P, 2), gaps (P,))``."""
    n_parts = max(1, min(n_parts, n_el)) if parallel else 1
    parts = np.empty(n_parts + 1, np.int64)
    for t in range(n_parts + 1):
        parts[t] = (t * n_el) // n_parts
    if parallel:
        return _sort_pairs_par(parts, chunk_base, chunk_n, pa, pb, pg, n_el)
    return _sort_pairs(parts, chunk_base, chunk_n, pa, pb, pg, n_el)


@njit(cache=True)
def _search_grid(x, elements, radius, skin, elem_fibre, elem_s_lo, elem_s_hi, reach, parallel, oversize_frac):
    """Boxes inflated by ``radius + skin / 2``, the cell grid and the search's data in cell order
    (:func:`_sort_into_cells`): ``(cs, dims, h_max, keys, start, sbox, sseg, sint, box_tol)``."""
    n_el = elements.shape[0]
    lo = np.empty((n_el, 3))
    hi = np.empty((n_el, 3))
    h_max, x_abs = _element_boxes(x, elements, radius, skin, lo, hi)
    h = _extent_quantile(lo, hi, h_max, oversize_frac)  # cells from the bulk of the extents
    gmin, cs, dims = _cell_grid(lo, hi, h, reach)
    keys, start, sbox, sseg, sint = _sort_into_cells(x, elements, radius, elem_fibre, elem_s_lo, elem_s_hi,
                                                     lo, hi, gmin, cs, dims, reach, h, skin, parallel)
    box_tol = 64.0 * 2.220446049250313e-16 * x_abs  # (round-off of box corners and closest points)
    return cs, dims, h_max, keys, start, sbox, sseg, sint, box_tol


@njit(cache=True)
def _build_pairs_gaps(x, elements, radius, skin, elem_fibre, elem_s_lo, elem_s_hi, exclusion_factor, reach=2,
                      n_chunks=1, parallel=False, cap_per_el=12, n_parts=2, oversize_frac=_OVERSIZE_FRAC):
    """Candidate segment pairs whose surfaces are at most ``skin`` apart (Verlet list), with gaps
    (``skin`` [m] one for all, or (E,) per element: a pair within ``(s_i + s_j) / 2``).

    Spatial hashing: boxes inflated by ``radius + skin / 2`` are binned by their centres into a
    grid of cells ``1 / reach`` of the largest box extent along each axis (boxes that overlap have
    centres at most that extent apart), counting-sorted by cell (a dense table of cell starts, no
    comparison sort); each element looks at the ``(2 reach + 1)^3`` cells around its own for
    partners later in cell order whose boxes overlap, whose boxes' Euclidean distance is within
    the skin, that are not excluded and whose exact surface distance is at most ``skin``. Half
    cells (``reach = 2``) test ~40 % fewer boxes than cells of the full extent with 27 neighbours.
    The pairs are put in order by a counting sort on the first element and an insertion sort of
    each element's few partners. No contact can be missed while the skin test of
    ``_affine_skin_test`` holds. Cost O(E + P + cells).

    Parameters
    ----------
    n_chunks : number of chunks (of the elements in cell order) searched independently (>= 1).
    parallel : search and sort the chunks over numba threads (the result is the same).
    cap_per_el : initial room for pairs per element of a chunk (a chunk that overflows is searched
        again with twice the room: rare; the result is the same).
    n_parts : with ``parallel``, ranges of first elements sorted independently (one per thread:
        each part reads the whole unsorted list).
    oversize_frac : the cells are sized from the box extent all but about this fraction of the
        elements stay within; the few larger ones search their own, larger neighbourhoods
        (0: from the largest extent, no oversize elements). The result is the same.

    Returns
    -------
    pairs : (P, 2) int64, rows (i, j) with i < j, sorted lexicographically.
    gaps : (P,) float64 lower bounds of the surface gaps now [m], as ``contact._pair_gaps``.
    """
    n_el = elements.shape[0]
    if n_el == 0:
        return np.empty((0, 2), np.int64), np.empty(0)
    cs, dims, h_max, keys, start, sbox, sseg, sint, box_tol = _search_grid(
        x, elements, radius, skin, elem_fibre, elem_s_lo, elem_s_hi, reach, parallel, oversize_frac)
    chunk_base, chunk_n, pa, pb, pg = _scan_all(n_el, n_chunks, cap_per_el, parallel, exclusion_factor, box_tol,
                                                reach, dims, cs, h_max, keys, start, sbox, sseg, sint,
                                                np.empty(0, np.int64), np.empty(0, np.bool_))
    return _sorted_pairs(chunk_base, chunk_n, pa, pb, pg, n_el, n_parts, parallel)


@njit(cache=True)
def _build_pairs(x, elements, radius, skin, elem_fibre, elem_s_lo, elem_s_hi, exclusion_factor):
    """The pairs of :func:`_build_pairs_gaps` alone: (P, 2) int64, sorted lexicographically."""
    return _build_pairs_gaps(x, elements, radius, skin, elem_fibre, elem_s_lo, elem_s_hi, exclusion_factor)[0]


@njit(cache=True)
def _hot_pairs_gaps(x, elements, radius, skin, elem_fibre, elem_s_lo, elem_s_hi, exclusion_factor, hot, parallel=False,
                    reach=2, oversize_frac=_OVERSIZE_FRAC, n_chunks=1, n_parts=2):
    """The pairs of :func:`_build_pairs_gaps` that involve a hot element (a partial rebuild).

    ``hot`` (E,) bool: the elements to search from; on return every oversize element is marked
    too (it owns its pairs in the search, so it is searched whenever any partner could be).
    The grid is built as for the full list; the search runs only from the hot elements, to every
    partner within the skin. Returns ``(pairs (P_hot, 2), gaps (P_hot,))`` sorted as the full list:
    exactly the full list's pairs with a hot element, with the same gaps. ``parallel``: the
    grid's data gathered, the hot elements searched in ``n_chunks`` chunks and their pairs sorted
    in ``n_parts`` ranges over numba threads (the same result as serial, bit for bit).
    """
    n_el = elements.shape[0]
    if n_el == 0:
        return np.empty((0, 2), np.int64), np.empty(0)
    cs, dims, h_max, keys, start, sbox, sseg, sint, box_tol = _search_grid(
        x, elements, radius, skin, elem_fibre, elem_s_lo, elem_s_hi, reach, parallel, oversize_frac)
    flag = np.zeros(n_el, np.bool_)  # per sorted position
    n_hot = 0
    for q in range(n_el):
        if sint[q, 4] != 0:
            hot[sint[q, 3]] = True
        if hot[sint[q, 3]]:
            flag[q] = True
            n_hot += 1
    hot_pos = np.empty(n_hot, np.int64)
    m = 0
    for q in range(n_el):
        if flag[q]:
            hot_pos[m] = q
            m += 1
    if n_hot == 0:
        return np.empty((0, 2), np.int64), np.empty(0)
    chunk_base, chunk_n, pa, pb, pg = _scan_all(n_hot, n_chunks, 24, parallel, exclusion_factor, box_tol, reach,
                                                dims, cs, h_max, keys, start, sbox, sseg, sint, hot_pos, flag)
    return _sorted_pairs(chunk_base, chunk_n, pa, pb, pg, n_el, n_parts, parallel)
