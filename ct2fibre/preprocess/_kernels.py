"""Numba kernels of the per-slice watershed (h-maxima flooding with separating lines).

One 2-D slice at a time: plain arrays in, labels written into a preallocated
array. The Python wrapper (:mod:`._watershed`) owns validation, padding and
threading; the kernels release the GIL (``nogil=True``) so slices run in
parallel threads.

Cost: O(P) per slice for P fibre pixels (a bucket queue on the quantised
distance; union-find with path halving for basin merges). Measured on
360 x 360 slices with ~270 touching fibres (benchmarks/bench_imaging.py):
~2.3 ms CPU per slice for distance transform + flooding (~50 MVoxel per
CPU-second), ~10x less CPU than scipy EDT + skimage h_maxima + watershed.
Tried and dropped (labels identical, no gain > 3 %): one fused neighbour
loop, int32 bucket heads, a branch-free single-label fast path, numpy
error model.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, inline="always")
def _find(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True, nogil=True)
def _flood_hmaxima(dist, h, levels_per_px, labels, nxt, state, lab, parent, peak):
    """Flood a padded distance map from its regional maxima, merging shallow basins.

    Parameters
    ----------
    dist : (Y + 2, X + 2) float32, C-contiguous
        Euclidean distance to the background, 0 outside the fibre mask; the
        one-pixel frame must be 0 (the wrapper pads).
    h : float
        Dynamic (px) below which two touching basins merge instead of being
        separated by a line (the h of h-maxima; ImageJ's "tolerance").
    levels_per_px : int
        Quantisation of the distance for the bucket queue.
    labels : (Y + 2, X + 2) int32, output
        Written: 1..n per basin, 0 for background and separating lines.
    nxt, lab, parent : (>= (Y+2)(X+2) + 1,) int32 scratch
    state : (>= (Y+2)(X+2),) uint8 scratch
    peak : (>= (Y+2)(X+2) + 1,) float32 scratch
        Work arrays reused between calls (allocating them per slice costs
        as much as the flooding: fresh pages fault in).

    Returns
    -------
    n : int
        Number of labels.
    """
    ny, nx = dist.shape
    n = ny * nx
    d1 = dist.ravel()
    l1 = labels.ravel()
    offs = np.array((-nx - 1, -nx, -nx + 1, -1, 1, nx - 1, nx, nx + 1), np.int64)
    dmax = np.float32(0.0)
    for p in range(n):
        nxt[p] = -1
        lab[p] = 0
        l1[p] = 0
        if d1[p] > dmax:
            dmax = d1[p]
        state[p] = 2 if d1[p] <= 0 else 0
    nlev = int(dmax * levels_per_px) + 2
    head = np.full(nlev, -1, np.int64)
    tail = np.full(nlev, -1, np.int64)
    nb = 0
    # seeds: local maxima (>= all 8 neighbours); plateaus give several seeds
    # that merge at once (dynamic 0 < h). The zero frame keeps p + o in range.
    for p in range(nx, n - nx):
        d = d1[p]
        if d <= 0:
            continue
        ismax = True
        for t in range(8):
            if d1[p + offs[t]] > d:
                ismax = False
                break
        if ismax:
            nb += 1
            lab[p] = nb
            parent[nb] = nb
            peak[nb] = d
            state[p] = 1
            lv = int((dmax - d) * levels_per_px)
            if head[lv] < 0:
                head[lv] = p
            else:
                nxt[tail[lv]] = p
            tail[lv] = p
    cur = 0
    while cur < nlev:
        p = head[cur]
        if p < 0:
            cur += 1
            continue
        head[cur] = nxt[p]
        dp = d1[p]
        # the labels around p decide: one basin -> join it; two -> merge or line
        root = -1
        isline = False
        if lab[p] > 0:
            root = _find(parent, lab[p])
        last_l = -1
        last_r = -1
        for t in range(8):
            q = p + offs[t]
            lq = lab[q]
            if state[q] != 2 or lq == 0:
                continue
            # neighbours mostly share one label: skip the union-find walk then
            # (a cached root can only go stale through a merge in this loop,
            # which also resets the cache)
            if lq == last_l:
                rq = last_r
            else:
                rq = _find(parent, lq)
                last_l = lq
                last_r = rq
            if root < 0:
                root = rq
            elif rq != root:
                if peak[rq] - dp < h or peak[root] - dp < h:
                    if peak[rq] > peak[root]:
                        parent[root] = rq
                        root = rq
                    else:
                        parent[rq] = root
                    last_l = -1
                else:
                    isline = True
        state[p] = 2
        if isline or root < 0:
            lab[p] = 0
            continue
        lab[p] = root
        for t in range(8):
            q = p + offs[t]
            if state[q] != 0:
                continue
            state[q] = 1
            lv = int((dmax - d1[q]) * levels_per_px)
            if lv < cur:
                lv = cur
            if head[lv] < 0:
                head[lv] = q
            else:
                nxt[tail[lv]] = q
            tail[lv] = q
    # resolve roots and number the basins 1..count in raster order
    count = 0
    for p in range(n):
        if lab[p] > 0:
            r = _find(parent, lab[p])
            if peak[r] >= 0:
                count += 1
                peak[r] = -count  # reuse peak as the new id (negative)
            l1[p] = -int(peak[r])
    # a line pixel whose neighbours now all belong to one basin (basins merged
    # after the line was drawn) joins it, unless that would make two labels touch
    for p in range(nx, n - nx):
        if d1[p] > 0 and l1[p] == 0:
            one = 0
            clash = False
            for t in range(8):
                v = l1[p + offs[t]]
                if v > 0:
                    if one == 0:
                        one = v
                    elif v != one:
                        clash = True
                        break
            if not clash and one > 0:
                l1[p] = -one
    for p in range(nx, n - nx):
        v = l1[p]
        if v < 0:
            ok = True
            for t in range(8):
                w = l1[p + offs[t]]
                if w < 0 and w != v:
                    ok = False
                    break
            l1[p] = -v if ok else 0
    return count
