"""Numba kernel shared by the model builder (overclosure) and the solver (contact): the closest
points of two line segments (plain floats in, parameters out) and the centreline distance of
two elements of a node array. Any length unit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["clamp01", "segment_closest_params", "segment_pair_distance"]

#: sin² of the angle below which two segments count as parallel
PARALLEL_SIN2 = 1e-6


@njit(cache=True, inline="always")
def clamp01(a):
    """``a`` clamped to [0, 1]."""
    if a < 0.0:
        return 0.0
    if a > 1.0:
        return 1.0
    return a


@njit(cache=True)
def segment_closest_params(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z):
    """Parameters (s, t) in [0, 1] of the closest points of segments P0P1 and Q0Q1.

    Robust for degenerate, parallel and crossing segments (Ericson, *Real-Time Collision
    Detection*, 2005, 5.1.9); parallel overlapping segments take the middle of their overlap, so
    the closest point does not jump between the ends. Constant cost (~40 flops).
    """
    d1x = p1x - p0x
    d1y = p1y - p0y
    d1z = p1z - p0z
    d2x = q1x - q0x
    d2y = q1y - q0y
    d2z = q1z - q0z
    rx = p0x - q0x
    ry = p0y - q0y
    rz = p0z - q0z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    tiny = 1e-300
    if a <= tiny and e <= tiny:
        return 0.0, 0.0
    if a <= tiny:
        return 0.0, clamp01(f / e)
    c = d1x * rx + d1y * ry + d1z * rz
    if e <= tiny:
        return clamp01(-c / a), 0.0
    b = d1x * d2x + d1y * d2y + d1z * d2z
    denom = a * e - b * b
    if denom > PARALLEL_SIN2 * a * e:
        s = clamp01((b * f - c * e) / denom)
    else:
        sq0 = -c / a
        sq1 = (b - c) / a
        lo = max(min(sq0, sq1), 0.0)
        hi = min(max(sq0, sq1), 1.0)
        if lo <= hi:
            s = 0.5 * (lo + hi)
        elif max(sq0, sq1) < 0.0:
            s = 0.0
        else:
            s = 1.0
    t = (b * s + f) / e
    if t < 0.0:
        t = 0.0
        s = clamp01(-c / a)
    elif t > 1.0:
        t = 1.0
        s = clamp01((b - c) / a)
    return s, t


@njit(cache=True)
def segment_pair_distance(x, elements, i, j):
    """Closest points of elements i and j and the distance between their centrelines.

    ``x`` (N, 3) node positions, ``elements`` (E, 2) node indices. Returns ``(s, t, d)``:
    the parameters of :func:`segment_closest_params` on each element and the distance
    (same unit as ``x``).
    """
    a0 = elements[i, 0]
    a1 = elements[i, 1]
    b0 = elements[j, 0]
    b1 = elements[j, 1]
    s, t = segment_closest_params(x[a0, 0], x[a0, 1], x[a0, 2], x[a1, 0], x[a1, 1], x[a1, 2],
                                  x[b0, 0], x[b0, 1], x[b0, 2], x[b1, 0], x[b1, 1], x[b1, 2])
    dx = (x[a0, 0] + s * (x[a1, 0] - x[a0, 0])) - (x[b0, 0] + t * (x[b1, 0] - x[b0, 0]))
    dy = (x[a0, 1] + s * (x[a1, 1] - x[a0, 1])) - (x[b0, 1] + t * (x[b1, 1] - x[b0, 1]))
    dz = (x[a0, 2] + s * (x[a1, 2] - x[a0, 2])) - (x[b0, 2] + t * (x[b1, 2] - x[b0, 2]))
    return s, t, np.sqrt(dx * dx + dy * dy + dz * dz)
