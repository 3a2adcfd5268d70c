"""Numba kernels for initial overclosure: segment pair distances (closest points from
``ct2fibre._shared._segment_kernels``, shared with the solver's contact) and resolution.

All lengths in one unit (the wrappers use μm). Arrays in, results written to
preallocated arrays; validation lives in ``_overclosure.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .._shared._segment_kernels import segment_closest_params as _closest_params
from .._shared._segment_kernels import segment_pair_distance


@njit(cache=True)
def _segment_distance(nodes, elements, e1, e2):
    """Distance between the centrelines of elements e1 and e2 (closest points)."""
    return segment_pair_distance(nodes, elements, e1, e2)[2]


@njit(cache=True, parallel=True)
def _pair_distances(nodes, elements, pairs, out_d):
    """Distance between the centrelines of element pairs. O(M) for M pairs, parallel."""
    for k in prange(pairs.shape[0]):
        out_d[k] = _segment_distance(nodes, elements, pairs[k, 0], pairs[k, 1])


@njit(cache=True)
def _move(nodes, disp, node, w, wsum2, ux, uy, uz, axial_fixed, ax, ay, az):
    f = w / wsum2
    mx, my, mz = f * ux, f * uy, f * uz
    if axial_fixed[node]:
        dot = mx * ax + my * ay + mz * az
        mx -= dot * ax
        my -= dot * ay
        mz -= dot * az
    nodes[node, 0] += mx
    nodes[node, 1] += my
    nodes[node, 2] += mz
    disp[node, 0] += mx
    disp[node, 1] += my
    disp[node, 2] += mz


@njit(cache=True)
def _resolve_pass(nodes, elements, radius, pairs, axial_fixed, axis, target_factor, disp):
    """One Gauss–Seidel pass over overlapping pairs, pushing each pair to contact.

    For a pair at centreline distance d < r1 + r2, the closest points move
    apart along their connecting line by half the gap each; each point's move
    is spread over its element's two nodes with the minimal-norm weights
    ``w_i / (w_a² + w_b²)`` (w = 1 − s, s), so the closest point moves exactly
    by its share. Nodes flagged ``axial_fixed`` (end-face nodes) only move in
    the plane normal to ``axis``. Updates ``nodes`` and the accumulated
    displacement ``disp`` in place; returns how many pairs were moved.
    Serial: O(M) for M pairs.
    """
    ax, ay, az = axis[0], axis[1], axis[2]
    moved = 0
    for k in range(pairs.shape[0]):
        e1 = pairs[k, 0]
        e2 = pairs[k, 1]
        a = elements[e1, 0]
        b = elements[e1, 1]
        c = elements[e2, 0]
        d = elements[e2, 1]
        s, t = _closest_params(
            nodes[a, 0], nodes[a, 1], nodes[a, 2], nodes[b, 0], nodes[b, 1], nodes[b, 2],
            nodes[c, 0], nodes[c, 1], nodes[c, 2], nodes[d, 0], nodes[d, 1], nodes[d, 2],
        )
        px = nodes[a, 0] + s * (nodes[b, 0] - nodes[a, 0])
        py = nodes[a, 1] + s * (nodes[b, 1] - nodes[a, 1])
        pz = nodes[a, 2] + s * (nodes[b, 2] - nodes[a, 2])
        qx = nodes[c, 0] + t * (nodes[d, 0] - nodes[c, 0])
        qy = nodes[c, 1] + t * (nodes[d, 1] - nodes[c, 1])
        qz = nodes[c, 2] + t * (nodes[d, 2] - nodes[c, 2])
        nx, ny, nz = qx - px, qy - py, qz - pz
        dist = np.sqrt(nx * nx + ny * ny + nz * nz)
        target = (radius[e1] + radius[e2]) * target_factor
        if dist >= target:
            continue
        if dist > 1e-12 * target:
            nx, ny, nz = nx / dist, ny / dist, nz / dist
        else:
            # centrelines touch: push along the normal of both tangents (or any normal of the first)
            t1x, t1y, t1z = nodes[b, 0] - nodes[a, 0], nodes[b, 1] - nodes[a, 1], nodes[b, 2] - nodes[a, 2]
            t2x, t2y, t2z = nodes[d, 0] - nodes[c, 0], nodes[d, 1] - nodes[c, 1], nodes[d, 2] - nodes[c, 2]
            nx, ny, nz = t1y * t2z - t1z * t2y, t1z * t2x - t1x * t2z, t1x * t2y - t1y * t2x
            nn = np.sqrt(nx * nx + ny * ny + nz * nz)
            if nn < 1e-12 * (t1x * t1x + t1y * t1y + t1z * t1z + 1e-300):
                if abs(t1x) < 0.9 * np.sqrt(t1x * t1x + t1y * t1y + t1z * t1z):
                    nx, ny, nz = 0.0, -t1z, t1y
                else:
                    nx, ny, nz = t1z, 0.0, -t1x
                nn = np.sqrt(nx * nx + ny * ny + nz * nz)
            nx, ny, nz = nx / nn, ny / nn, nz / nn
        half = 0.5 * (target - dist)
        w1a, w1b = 1.0 - s, s
        w2a, w2b = 1.0 - t, t
        s1 = w1a * w1a + w1b * w1b
        s2 = w2a * w2a + w2b * w2b
        _move(nodes, disp, a, w1a, s1, -half * nx, -half * ny, -half * nz, axial_fixed, ax, ay, az)
        _move(nodes, disp, b, w1b, s1, -half * nx, -half * ny, -half * nz, axial_fixed, ax, ay, az)
        _move(nodes, disp, c, w2a, s2, half * nx, half * ny, half * nz, axial_fixed, ax, ay, az)
        _move(nodes, disp, d, w2b, s2, half * nx, half * ny, half * nz, axial_fixed, ax, ay, az)
        moved += 1
    return moved


@njit(cache=True)
def _sweep_frames(nodes, node_start, tangent, e1, e2):
    """Rotation-minimising frames along each fibre (parallel transport of the section axes).

    ``tangent[i]`` is the mean of the unit directions of the elements meeting at node i;
    ``e1`` starts perpendicular to the first tangent and is carried along by projecting the
    previous ``e1`` onto the plane normal to the next tangent; ``e2 = tangent x e1``.
    Results are written to the (N, 3) output arrays. O(N), serial per fibre.
    """
    for f in range(node_start.shape[0] - 1):
        a = node_start[f]
        b = node_start[f + 1]
        for i in range(a, b):
            tx = 0.0
            ty = 0.0
            tz = 0.0
            if i > a:
                dx = nodes[i, 0] - nodes[i - 1, 0]
                dy = nodes[i, 1] - nodes[i - 1, 1]
                dz = nodes[i, 2] - nodes[i - 1, 2]
                dn = np.sqrt(dx * dx + dy * dy + dz * dz) + 1e-300
                tx += dx / dn
                ty += dy / dn
                tz += dz / dn
            if i < b - 1:
                dx = nodes[i + 1, 0] - nodes[i, 0]
                dy = nodes[i + 1, 1] - nodes[i, 1]
                dz = nodes[i + 1, 2] - nodes[i, 2]
                dn = np.sqrt(dx * dx + dy * dy + dz * dz) + 1e-300
                tx += dx / dn
                ty += dy / dn
                tz += dz / dn
            tn = np.sqrt(tx * tx + ty * ty + tz * tz)
            if tn < 1e-12:  # a hairpin: keep the previous tangent
                tx, ty, tz = tangent[i - 1, 0], tangent[i - 1, 1], tangent[i - 1, 2]
            else:
                tx, ty, tz = tx / tn, ty / tn, tz / tn
            tangent[i, 0], tangent[i, 1], tangent[i, 2] = tx, ty, tz
            if i == a:
                # any unit vector normal to the first tangent
                if abs(tx) < 0.9:
                    px, py, pz = 1.0, 0.0, 0.0
                else:
                    px, py, pz = 0.0, 1.0, 0.0
            else:
                px, py, pz = e1[i - 1, 0], e1[i - 1, 1], e1[i - 1, 2]
            dot = px * tx + py * ty + pz * tz
            px, py, pz = px - dot * tx, py - dot * ty, pz - dot * tz
            pn = np.sqrt(px * px + py * py + pz * pz)
            if pn < 1e-12:  # the previous axis lies along the new tangent: pick a fresh normal
                if abs(tx) < 0.9:
                    px, py, pz = 1.0 - tx * tx, -tx * ty, -tx * tz
                else:
                    px, py, pz = -ty * tx, 1.0 - ty * ty, -ty * tz
                pn = np.sqrt(px * px + py * py + pz * pz)
            px, py, pz = px / pn, py / pn, pz / pn
            e1[i, 0], e1[i, 1], e1[i, 2] = px, py, pz
            e2[i, 0] = ty * pz - tz * py
            e2[i, 1] = tz * px - tx * pz
            e2[i, 2] = tx * py - ty * px



@njit(cache=True, parallel=True)
def _grid_pairs(nodes, elements, radius, element_fibre, mid, half_len, margin, gap,
                cell_keys, cell_start, cell_elems, dims, offsets, out):
    """Element pairs within their radii + ``margin`` from a uniform grid of element midpoints.

    Cells of edge >= the largest possible midpoint distance of a near pair hold the elements
    ``cell_elems[cell_start[c]:cell_start[c + 1]]`` (sorted ``cell_keys``, linear index
    ``(iz * ny + iy) * nx + ix`` with ``dims = (nx, ny, nz)``). Each cell is paired with
    itself and its 13 forward neighbours, so every pair is visited once. Same-fibre pairs
    at most ``gap`` elements apart are skipped. First pass (``out`` of shape (0, 2)):
    returns the per-cell counts in ``offsets[c + 1]``; second pass: fills ``out`` from
    ``offsets[c]`` (the exclusive prefix sum). Pairs are written with i < j.
    """
    n_cells = cell_keys.shape[0]
    fill = out.shape[0] > 0
    nx, ny, nz = dims[0], dims[1], dims[2]
    for c in prange(n_cells):
        key = cell_keys[c]
        ix = key % nx
        iy = (key // nx) % ny
        iz = key // (nx * ny)
        k = offsets[c] if fill else 0
        for o in range(14):
            if o == 0:
                ox, oy, oz = 0, 0, 0
            else:
                q = o + 13  # offsets 14..26 of the 27-stencil index: the forward half
                ox, oy, oz = q % 3 - 1, (q // 3) % 3 - 1, q // 9 - 1
            jx, jy, jz = ix + ox, iy + oy, iz + oz
            if jx < 0 or jy < 0 or jz < 0 or jx >= nx or jy >= ny or jz >= nz:
                continue
            nkey = (jz * ny + jy) * nx + jx
            cn = np.searchsorted(cell_keys, nkey)
            if cn >= n_cells or cell_keys[cn] != nkey:
                continue
            for ii in range(cell_start[c], cell_start[c + 1]):
                i = cell_elems[ii]
                j0 = ii + 1 if o == 0 else cell_start[cn]
                for jj in range(j0, cell_start[cn + 1]):
                    j = cell_elems[jj]
                    if element_fibre[i] == element_fibre[j] and abs(i - j) <= gap:
                        continue
                    reach = radius[i] + radius[j] + margin
                    dx = mid[i, 0] - mid[j, 0]
                    dy = mid[i, 1] - mid[j, 1]
                    dz = mid[i, 2] - mid[j, 2]
                    lim = half_len[i] + half_len[j] + reach
                    if dx * dx + dy * dy + dz * dz > lim * lim:
                        continue
                    if _segment_distance(nodes, elements, i, j) > reach:
                        continue
                    if fill:
                        if i < j:
                            out[k, 0] = i
                            out[k, 1] = j
                        else:
                            out[k, 0] = j
                            out[k, 1] = i
                    k += 1
        if not fill:
            offsets[c + 1] = k
