"""Numba kernel shared by the model builder (overclosure) and the solver (contact): the closest
points of two line segments (plain floats in, parameters out) and the centreline distance of
two elements of a node array. Any length unit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["clamp01", "segment_closest_params", "segment_contact_point", "segment_pair_distance"]

#: sin² of the angle below which two segments count as parallel
PARALLEL_SIN2 = 1e-6
#: contact points of nearly parallel segments (:func:`segment_contact_point`): the middle of their
#: overlap below this sin² of their angle (5.7°), the exact closest points above
#: ``CONTACT_EXACT_SIN2`` (10°), blended in between
CONTACT_MID_SIN2 = 1e-2
CONTACT_EXACT_SIN2 = 3e-2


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
    d1x, d1y, d1z, d2x, d2y, d2z, rx, ry, rz, a, b, c, e, f = _dots(p0x, p0y, p0z, p1x, p1y, p1z,
                                                                    q0x, q0y, q0z, q1x, q1y, q1z)
    tiny = 1e-300
    if a <= tiny and e <= tiny:
        return 0.0, 0.0
    if a <= tiny:
        return 0.0, clamp01(f / e)
    if e <= tiny:
        return clamp01(-c / a), 0.0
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


@njit(cache=True, inline="always")
def _dots(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z):
    """``d1 = P1 - P0, d2 = Q1 - Q0, r = P0 - Q0`` and ``a = d1·d1, b = d1·d2, c = d1·r, e = d2·d2,
    f = d2·r`` (Ericson's notation, as in :func:`segment_closest_params`)."""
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
    b = d1x * d2x + d1y * d2y + d1z * d2z
    c = d1x * rx + d1y * ry + d1z * rz
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    return d1x, d1y, d1z, d2x, d2y, d2z, rx, ry, rz, a, b, c, e, f


@njit(cache=True, inline="always")
def _proj_grad(vx, vy, vz, dx, dy, dz, a, sq):
    """Gradient of ``sq = v · d / a`` (v = Q - P0, d = P1 - P0, a = d · d) with respect to P1 and Q
    (P0's is minus their sum): ``(g_p1 (3), g_q (3))``."""
    return ((vx - 2.0 * sq * dx) / a, (vy - 2.0 * sq * dy) / a, (vz - 2.0 * sq * dz) / a,
            dx / a, dy / a, dz / a)


@njit(cache=True, inline="always")  # (inlined, the callers' constant grad flag prunes the other branch: see docs/solver.md)
def segment_contact_point(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z, grad):
    """Contact point parameters ``(s, t)`` of segments P0P1 and Q0Q1, and ``ds/dx`` if ``grad``.

    Crossing segments take their exact closest points (:func:`segment_closest_params`). Nearly
    parallel ones have those at one end of their overlap, and they jump to the other end when
    the tilt between the segments changes sign: a contact force there see-saws from end to end,
    and in a dense yarn that chatter creates energy step after step. So below
    ``CONTACT_MID_SIN2`` (sin² of the angle) the contact takes ``s`` at the middle of the overlap
    on P0P1, above ``CONTACT_EXACT_SIN2`` the exact closest point, and in between a smoothstep
    blend of the two (in sin²); ``t`` is the point of Q0Q1 closest to P(s) (clamped). Then
    ``(s, t)`` move continuously, and ``t`` is optimal for ``s``, so the gradient of the distance
    ``|P(s) - Q(t)|`` is the usual one at fixed ``(s, t)`` plus ``(n · (P1 - P0)) ds/dx``: the
    contact's forces carry that term (see :func:`solver._kernels.contact._scatter_forces`), which
    keeps them conservative. Below 10° the distance at these points exceeds the minimum by at
    most ``sin · L / 2`` (segment length L).

    Returns
    -------
    s, t, g : float, float, tuple of 12 floats
        ``g`` = ``ds/dP0, ds/dP1, ds/dQ0, ds/dQ1`` (3 each; zeros unless ``grad`` and the
        segments are within 10° of parallel: the exact closest points need no such term).
    """
    z = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    d1x, d1y, d1z, d2x, d2y, d2z, rx, ry, rz, a, b, c, e, f = _dots(p0x, p0y, p0z, p1x, p1y, p1z,
                                                                    q0x, q0y, q0z, q1x, q1y, q1z)
    denom = a * e - b * b
    if a <= 1e-300 or e <= 1e-300 or denom >= CONTACT_EXACT_SIN2 * a * e:
        s, t = segment_closest_params(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z)
        return s, t, z
    sq0 = -c / a  # Q0 and Q1 projected on the line of P0P1
    sq1 = (b - c) / a
    mn = min(sq0, sq1)
    mx = max(sq0, sq1)
    lo = max(mn, 0.0)
    hi = min(mx, 1.0)
    if lo <= hi:  # the middle of the overlap; its ends are Q0's or Q1's projection, or 0 / 1
        s = 0.5 * (lo + hi)
        w_q0 = 0.5 * ((1.0 if (mn > 0.0 and sq0 <= sq1) else 0.0) + (1.0 if (mx < 1.0 and sq0 > sq1) else 0.0))
        w_q1 = 0.5 * ((1.0 if (mn > 0.0 and sq0 > sq1) else 0.0) + (1.0 if (mx < 1.0 and sq0 <= sq1) else 0.0))
    else:  # no overlap: end to end
        s = 0.0 if mx < 0.0 else 1.0
        w_q0 = 0.0
        w_q1 = 0.0
    sig = denom / (a * e)
    blend = sig > CONTACT_MID_SIN2
    w = 1.0
    if blend:
        u = (CONTACT_EXACT_SIN2 - sig) / (CONTACT_EXACT_SIN2 - CONTACT_MID_SIN2)  # 1 -> 0
        w = u * u * (3.0 - 2.0 * u)
        sx, tx = segment_closest_params(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z)
        sm = s
        s = w * sm + (1.0 - w) * sx
    t = clamp01((b * s + f) / e)
    if not grad:
        return s, t, z
    # d s_mid / dx: the projections' gradients, weighted by how they make the overlap's ends
    # (scalars: no array per pair in the kernels' loops)
    g3 = g4 = g5 = g6 = g7 = g8 = g9 = g10 = g11 = 0.0  # (P1, Q0, Q1; P0's from translation)
    if w_q0 != 0.0:
        h0, h1, h2, h3, h4, h5 = _proj_grad(q0x - p0x, q0y - p0y, q0z - p0z, d1x, d1y, d1z, a, sq0)
        g3 += w_q0 * h0
        g4 += w_q0 * h1
        g5 += w_q0 * h2
        g6 += w_q0 * h3
        g7 += w_q0 * h4
        g8 += w_q0 * h5
    if w_q1 != 0.0:
        h0, h1, h2, h3, h4, h5 = _proj_grad(q1x - p0x, q1y - p0y, q1z - p0z, d1x, d1y, d1z, a, sq1)
        g3 += w_q1 * h0
        g4 += w_q1 * h1
        g5 += w_q1 * h2
        g9 += w_q1 * h3
        g10 += w_q1 * h4
        g11 += w_q1 * h5
    if blend:
        # s = w s_mid + (1 - w) s_x: w times the above, (1 - w) d s_x, (s_mid - s_x) dw
        x3, x4, x5, x6, x7, x8, x9, x10, x11 = _exact_param_grad(
            p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z)
        v = 1.0 - w
        g3 = w * g3 + v * x3
        g4 = w * g4 + v * x4
        g5 = w * g5 + v * x5
        g6 = w * g6 + v * x6
        g7 = w * g7 + v * x7
        g8 = w * g8 + v * x8
        g9 = w * g9 + v * x9
        g10 = w * g10 + v * x10
        g11 = w * g11 + v * x11
        # dw = w'(u) du, du = -d sig / (EXACT - MID), sig = 1 - b^2 / (a e):
        # d sig / d d1 = -2 b d2 / (a e) + 2 b^2 d1 / (a^2 e), d sig / d d2 likewise
        k = -(sm - sx) * 6.0 * u * (1.0 - u) / (CONTACT_EXACT_SIN2 - CONTACT_MID_SIN2)
        c1 = -2.0 * b / (a * e)
        c2 = 2.0 * b * b / (a * a * e)
        c3 = 2.0 * b * b / (a * e * e)
        g3 += k * (c1 * d2x + c2 * d1x)  # d1 = P1 - P0
        g4 += k * (c1 * d2y + c2 * d1y)
        g5 += k * (c1 * d2z + c2 * d1z)
        g9 += k * (c1 * d1x + c3 * d2x)  # d2 = Q1 - Q0
        g10 += k * (c1 * d1y + c3 * d2y)
        g11 += k * (c1 * d1z + c3 * d2z)
        g6 -= k * (c1 * d1x + c3 * d2x)  # (Q0: minus the d2 part)
        g7 -= k * (c1 * d1y + c3 * d2y)
        g8 -= k * (c1 * d1z + c3 * d2z)
    # P0's gradient: minus the others' (s does not change under a translation)
    g0 = -(g3 + g6 + g9)
    g1 = -(g4 + g7 + g10)
    g2 = -(g5 + g8 + g11)
    return s, t, (g0, g1, g2, g3, g4, g5, g6, g7, g8, g9, g10, g11)


@njit(cache=True)
def _exact_param_grad(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z):
    """``ds/dx`` with respect to P1, Q0 and Q1 (9 floats; P0's is minus their sum) of the exact
    closest point ``s`` of :func:`segment_closest_params` for non-parallel segments, branch by
    branch: interior, clamped (0), or the projection of a clamped end of Q0Q1."""
    d1x, d1y, d1z, d2x, d2y, d2z, rx, ry, rz, a, b, c, e, f = _dots(p0x, p0y, p0z, p1x, p1y, p1z,
                                                                    q0x, q0y, q0z, q1x, q1y, q1z)
    denom = a * e - b * b
    s0 = (b * f - c * e) / denom
    t = (b * clamp01(s0) + f) / e
    if t < 0.0 or t > 1.0:  # s = the projection of Q0 (t < 0) or Q1 on P0P1, clamped
        sq = -c / a if t < 0.0 else (b - c) / a
        if sq <= 0.0 or sq >= 1.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        if t < 0.0:
            h0, h1, h2, h3, h4, h5 = _proj_grad(q0x - p0x, q0y - p0y, q0z - p0z, d1x, d1y, d1z, a, sq)
            return h0, h1, h2, h3, h4, h5, 0.0, 0.0, 0.0
        h0, h1, h2, h3, h4, h5 = _proj_grad(q1x - p0x, q1y - p0y, q1z - p0z, d1x, d1y, d1z, a, sq)
        return h0, h1, h2, 0.0, 0.0, 0.0, h3, h4, h5
    if s0 <= 0.0 or s0 >= 1.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    # s0 = N / D with N = b f - c e, D = a e - b^2, as functions of d1, d2 and r
    sd1x = (f * d2x - e * rx - s0 * 2.0 * (e * d1x - b * d2x)) / denom
    sd1y = (f * d2y - e * ry - s0 * 2.0 * (e * d1y - b * d2y)) / denom
    sd1z = (f * d2z - e * rz - s0 * 2.0 * (e * d1z - b * d2z)) / denom
    sd2x = (b * rx + f * d1x - 2.0 * c * d2x - s0 * 2.0 * (a * d2x - b * d1x)) / denom
    sd2y = (b * ry + f * d1y - 2.0 * c * d2y - s0 * 2.0 * (a * d2y - b * d1y)) / denom
    sd2z = (b * rz + f * d1z - 2.0 * c * d2z - s0 * 2.0 * (a * d2z - b * d1z)) / denom
    srx = (b * d2x - e * d1x) / denom
    sry = (b * d2y - e * d1y) / denom
    srz = (b * d2z - e * d1z) / denom
    # d1 = P1 - P0, d2 = Q1 - Q0, r = P0 - Q0
    return sd1x, sd1y, sd1z, -sd2x - srx, -sd2y - sry, -sd2z - srz, sd2x, sd2y, sd2z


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
