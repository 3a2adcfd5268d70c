"""Numba kernel of the fused per-slice median + threshold (a majority filter).

For a window of ``k x k`` grey values, ``median > T`` exactly when at least
``(k*k + 1) // 2`` of them are ``> T`` (the median is the middle order
statistic and thresholding is monotone). So the binary mask of the
median-filtered slice is the majority filter of the thresholded slice, a
sliding count that needs no sort: one pass reading the grey slice and
writing the mask, with the edge rows and columns replicated like
``cv2.medianBlur`` / ``scipy.ndimage.median_filter(mode="nearest")``.

Cost: O(k) per pixel (threshold once, a vertical count over k rows, a
horizontal sum over k columns), branch-free uint8 lanes that LLVM
vectorises. Measured on 360 x 360 uint8 slices, 1 thread: 1.07 ms for 64
slices (7.8 GVoxel/s, half the rate of ``numpy.copy`` of the same stack),
against 2.0 ms for ``cv2.medianBlur(3)`` alone and ~2.8 ms with
``cv2.threshold`` after it.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _median_threshold_slices(src, thr, k, tb, col, out):
    """Mask ``median_k(src[i]) > thr`` of every slice, written as 0/1 into ``out``.

    Parameters
    ----------
    src : (n, Y, X) integer array, C-contiguous
        Grey slices.
    thr : scalar of ``src``'s dtype
        Integer cut: fibre is ``value > thr`` (the wrapper floors a float
        threshold and handles thresholds outside the dtype's range).
    k : int
        Odd window side (px), ``k * k <= 255`` (counts are uint8).
    tb : (Y, X) uint8 scratch
        The thresholded slice.
    col : (X + k - 1,) uint8 scratch
        Vertical counts of one row with ``k // 2`` replicated columns at each end.
    out : (n, Y, X) uint8, output
        1 where the median of the window is ``> thr``, else 0.
    """
    n, ny, nx = src.shape
    h = k // 2
    need = np.uint8((k * k + 1) // 2)
    one = np.uint8(1)
    zero = np.uint8(0)
    for i in range(n):
        img = src[i]
        for y in range(ny):
            r = img[y]
            t = tb[y]
            for j in range(nx):
                t[j] = one if r[j] > thr else zero
        for y in range(ny):
            c = col[h : h + nx]
            if k == 3:  # the study's size: unrolled, uint8 lanes
                r0 = tb[max(y - 1, 0)]
                r1 = tb[y]
                r2 = tb[min(y + 1, ny - 1)]
                for j in range(nx):
                    c[j] = np.uint8(np.uint8(r0[j] + r1[j]) + r2[j])
            else:
                c[:] = 0
                for dy in range(-h, h + 1):
                    r0 = tb[min(max(y + dy, 0), ny - 1)]
                    for j in range(nx):
                        c[j] = np.uint8(c[j] + r0[j])
            for j in range(h):
                col[j] = col[h]
                col[h + nx + j] = col[h + nx - 1]
            d = out[i, y]
            if k == 3:
                for j in range(nx):
                    s = np.uint8(np.uint8(col[j] + col[j + 1]) + col[j + 2])
                    d[j] = one if s >= need else zero
            else:
                for j in range(nx):
                    s = np.uint8(0)
                    for dx in range(k):
                        s = np.uint8(s + col[j + dx])
                    d[j] = one if s >= need else zero
