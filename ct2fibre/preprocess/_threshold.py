"""Global thresholds: Otsu on a histogram of the whole stack (or a slice sample).

One threshold for the whole stack keeps the slices consistent (a per-slice
Otsu jumps with the slice content). The histogram is exact for 8- and 16-bit
data (one bin per grey value) and 1024 bins over the sampled range for float.
"""

from __future__ import annotations

import logging
import threading

import cv2
import numpy as np

from .._shared.errors import InputError
from ._kernels_threshold import _median_threshold_slices

__all__ = [
    "grey_histogram",
    "otsu_from_histogram",
    "otsu_threshold",
    "sample_indices",
    "apply_threshold",
    "median_threshold",
    "fused_ok",
]

logger = logging.getLogger(__name__)

_FLOAT_BINS = 1024


def sample_indices(nz: int, max_slices: int | None) -> np.ndarray:
    """Indices of the slices used for a threshold: all, or ``max_slices`` evenly spread.

    The same indices are used by the in-memory, streaming and dask paths, so
    they all reach the same threshold.
    """
    if max_slices is None or nz <= max_slices:
        return np.arange(nz)
    if max_slices < 1:
        raise InputError(f"threshold sample must be >= 1 slice, got {max_slices}")
    return np.unique(np.linspace(0, nz - 1, int(max_slices)).round().astype(np.int64))


def grey_histogram(data: np.ndarray, *, value_range: tuple[float, float] | None = None):
    """Histogram ``(counts, bin_centres)`` of ``data`` (any shape).

    Integer data get one bin per grey value from 0 (uint8, uint16) or from the
    minimum; float data get 1024 bins over ``value_range`` (default: the data
    range).
    """
    a = np.asarray(data)
    if a.dtype == np.bool_:
        a = a.view(np.uint8)
    if a.dtype in (np.uint8, np.uint16):
        nb = 256 if a.dtype == np.uint8 else 65536
        counts = np.zeros(nb, np.int64)
        # cv2.calcHist: ~20x faster than np.bincount (which widens to intp);
        # float32 counts are exact below 2**24, so accumulate <= 4 Mpx at a time
        flat = np.ascontiguousarray(a).reshape(-1)
        step = 1 << 22
        for i in range(0, flat.size, step):
            part = flat[i : i + step]
            h = cv2.calcHist([part.reshape(1, -1)], [0], None, [nb], [0, nb])
            counts += h.ravel().astype(np.int64)
        return counts, np.arange(nb, dtype=np.float64)
    if np.issubdtype(a.dtype, np.integer):
        lo, hi = int(a.min()), int(a.max())
        counts = np.bincount((a.ravel().astype(np.int64) - lo), minlength=hi - lo + 1)
        return counts.astype(np.int64), np.arange(lo, hi + 1, dtype=np.float64)
    finite = a[np.isfinite(a)]
    if finite.size == 0:
        raise InputError("volume has no finite grey values: cannot compute a threshold")
    lo, hi = value_range if value_range is not None else (float(finite.min()), float(finite.max()))
    if hi <= lo:
        hi = lo + 1.0
    counts, edges = np.histogram(finite, bins=_FLOAT_BINS, range=(lo, hi))
    return counts.astype(np.int64), 0.5 * (edges[:-1] + edges[1:])


def otsu_from_histogram(counts: np.ndarray, centres: np.ndarray) -> float:
    """Otsu's threshold from a histogram; foreground is ``value > threshold``.

    Maximises the between-class variance over the cut points. A histogram
    with a single occupied bin returns that value (everything background).
    """
    counts = np.asarray(counts, dtype=np.float64)
    centres = np.asarray(centres, dtype=np.float64)
    nz = np.flatnonzero(counts)
    if nz.size == 0:
        raise InputError("empty histogram: no voxels to threshold")
    if nz.size == 1:
        logger.warning("the stack has a single grey value %g: the fibre mask is empty", centres[nz[0]])
        return float(centres[nz[0]])
    c = counts[nz[0] : nz[-1] + 1]
    x = centres[nz[0] : nz[-1] + 1]
    w0 = np.cumsum(c)
    w1 = w0[-1] - w0
    s0 = np.cumsum(c * x)
    m0 = s0 / w0
    with np.errstate(divide="ignore", invalid="ignore"):
        m1 = (s0[-1] - s0) / w1
        var = w0 * w1 * (m0 - m1) ** 2
    var[~np.isfinite(var)] = -1.0
    best = np.flatnonzero(var == var.max())
    # the cut is "<= x[i] is background": take the middle of a flat maximum
    return float(x[best[len(best) // 2]])


def otsu_threshold(volume: np.ndarray) -> float:
    """Otsu threshold of an in-memory array (one histogram of all voxels)."""
    return otsu_from_histogram(*grey_histogram(volume))


def apply_threshold(img: np.ndarray, value: float, out: np.ndarray | None = None) -> np.ndarray:
    """Binary mask ``img > value`` as uint8 0/1 (written into ``out`` if given).

    uint8 / uint16 go through ``cv2.threshold`` (``src > floor(value)``, the
    same as ``src > value`` for integers; ~5x faster than numpy).
    """
    a = np.asarray(img)
    if a.dtype in (np.uint8, np.uint16) and a.ndim >= 1 and a.size and a.flags.c_contiguous:
        v = float(value)
        hi = np.iinfo(a.dtype).max
        if np.isfinite(v) and 0 <= v < hi:
            a2 = a.reshape(-1, a.shape[-1])
            if a.dtype == np.uint8 and out is not None and out.dtype == np.uint8 and out.shape == a.shape \
                    and out.flags.c_contiguous:
                cv2.threshold(a2, np.floor(v), 1, cv2.THRESH_BINARY, dst=out.reshape(a2.shape))
                return out
            _, r = cv2.threshold(a2, np.floor(v), 1, cv2.THRESH_BINARY)
            r = r.astype(np.uint8, copy=False).reshape(a.shape)
            if out is None:
                return r
            out[...] = r
            return out
    res = np.greater(a, value, out=None if out is None else out.view(np.bool_))
    return res.view(np.uint8) if out is None else out


def fused_ok(dtype, size: int) -> bool:
    """Whether :func:`median_threshold` applies: native-order integer grey values and ``size**2 <= 255``."""
    dt = np.dtype(dtype)
    return np.issubdtype(dt, np.integer) and dt.isnative and 1 < size and size * size <= 255


_fused_scratch = threading.local()


def median_threshold(src: np.ndarray, size: int, value: float, out: np.ndarray) -> np.ndarray:
    """Per-slice ``median(src, size) > value`` as uint8 0/1 into ``out``, in one pass.

    Exactly :func:`apply_threshold` of the per-slice median (edges
    replicated): the median of a window exceeds ``value`` iff a majority
    of its values do (see :mod:`._kernels_threshold`). Needs
    :func:`fused_ok`; ``src`` (n, Y, X) C-contiguous, ``out`` uint8 of the
    same shape. Releases the GIL (threads may call it on different slices).
    """
    info = np.iinfo(src.dtype)
    v = float(value)
    if not v >= info.min:  # every value is above (NaN: none is, like numpy's ``>``)
        out[...] = 0 if np.isnan(v) else 1
        return out
    if v >= info.max:
        out[...] = 0
        return out
    thr = src.dtype.type(np.floor(v))  # x > v  <=>  x > floor(v) for integers
    nx = src.shape[2]
    w = getattr(_fused_scratch, "w", None)
    if w is None or w[0].shape != (size, nx):
        w = (np.empty((size, nx), np.uint8), np.empty(nx + size - 1, np.uint8))
        _fused_scratch.w = w
    _median_threshold_slices(src, thr, int(size), w[0], w[1], out)
    return out
