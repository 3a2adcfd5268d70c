"""Numba kernel of the fused per-slice median + threshold (a majority filter).

For a window of ``k x k`` grey values, ``median > T`` exactly when at least
``(k*k + 1) // 2`` of them are ``> T`` (the median is the middle order
statistic and thresholding is monotone). So the binary mask of the
median-filtered slice is the majority filter of the thresholded slice, a
sliding count that needs no sort: one pass reading the grey slice and
writing the mask, with the edge rows and columns replicated like
``cv2.medianBlur`` / ``scipy.ndimage.median_filter(mode="nearest")``.

Cost: O(k) per pixel (each row thresholded once into a ring of k rows
that stays in L1, a vertical count over the ring, a horizontal sum over k
columns), branch-free uint8 lanes that LLVM vectorises. Measured on the
160 x 360 x 360 uint8 benchmark stack, 1 thread, one process (load ~9 on 2
CPUs): 4.5 ms (4.6 GVoxel/s; ``numpy.copy`` 1.45 ms), against 5.6 ms for a
version thresholding whole slices first and ~10 ms CPU for
``cv2.medianBlur(3)`` + ``cv2.threshold``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _median_threshold_slices(src, thr, k, rb, col, out):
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
    rb : (k, X) uint8 scratch
        Ring of the thresholded rows y - k//2 .. y + k//2 (row r in ``rb[r % k]``,
        rows outside the slice replicated from its edge).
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
        # rows -h..h-1 (clamped) before the first output row
        for r in range(-h, h):
            rr = min(max(r, 0), ny - 1)
            t = rb[(r + k) % k]
            row = img[rr]
            for j in range(nx):
                t[j] = one if row[j] > thr else zero
        for y in range(ny):
            r = y + h
            rr = min(r, ny - 1)
            t = rb[r % k]
            row = img[rr]
            for j in range(nx):
                t[j] = one if row[j] > thr else zero
            c = col[h : h + nx]
            if k == 3:
                r0 = rb[(y - 1 + k) % k]
                r1 = rb[y % k]
                r2 = rb[(y + 1) % k]
                for j in range(nx):
                    c[j] = np.uint8(np.uint8(r0[j] + r1[j]) + r2[j])
            else:
                c[:] = 0
                for dy in range(k):
                    r0 = rb[dy]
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
