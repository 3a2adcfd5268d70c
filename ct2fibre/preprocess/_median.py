"""Median filter of (Z, Y, X) stacks, per slice (2-D, the study's way) or 3-D.

Implementation choice (measured, ``benchmarks/bench_imaging.py``): on
uint8 slices ``cv2.medianBlur`` (any odd size) and on uint16/float32 slices
for sizes 3 and 5 it is several hundred times faster than
``scipy.ndimage.median_filter`` and gives identical results (both replicate
the edge pixels); other dtypes and sizes, and the 3-D mode, fall back to
scipy. A run of slices is filtered by ONE ``cv2.medianBlur`` call on the
slices stacked into a tall 2-D image (one call per slice costs more than
the 3x3 median itself); the ``size // 2`` rows at each slice's top and
bottom, which there see the neighbouring slice, are then recomputed from
small stacked blocks with the edge rows replicated, so the result is
exactly the per-slice median. Runs go to a thread pool (OpenCV releases
the GIL; ``cv2.medianBlur`` and ``cv2.threshold`` do not use OpenCV's own
thread pool -- measured the same wall and CPU time with
``cv2.setNumThreads(1)`` and ``(2)`` -- so our threads do not oversubscribe
the cores). When a threshold follows, :mod:`._kernels_threshold` does both
in one pass without this filter.
"""

from __future__ import annotations

import logging
import os
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import scipy.ndimage as ndi

from .._shared.errors import InputError
from .._shared.validation import check_volume

__all__ = ["median", "default_threads"]

logger = logging.getLogger(__name__)

_MODES = ("per-slice", "3d")


def default_threads() -> int:
    """Threads used by default: the CPUs this process may run on, at most 8."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, min(8, n))


def _check_size(size) -> int:
    try:
        k = int(size)
    except (TypeError, ValueError):
        raise InputError(f"median size must be an odd integer number of voxels, got {size!r}") from None
    if k != size or k < 1 or k % 2 == 0:
        raise InputError(f"median size must be an odd integer >= 1 (voxels), got {size!r}")
    return k


def _cv2_ok(dtype: np.dtype, k: int) -> bool:
    if dtype == np.uint8:
        return k < 256
    return dtype in (np.uint16, np.float32) and k in (3, 5)


def median_slice(img: np.ndarray, size: int) -> np.ndarray:
    """Median of one 2-D slice (edges replicated), fastest correct backend."""
    if size == 1:
        return img.copy()
    if _cv2_ok(img.dtype, size):
        return cv2.medianBlur(np.ascontiguousarray(img), size)
    return ndi.median_filter(img, size=size, mode="nearest")


def median_tall(src: np.ndarray, size: int, dst: np.ndarray) -> np.ndarray:
    """Per-slice median of a C-contiguous (n, Y, X) run into ``dst`` with few OpenCV calls.

    Exactly :func:`median_slice` of every slice (requires an OpenCV dtype
    and ``Y >= 2 * size``): the tall image gives every row whose window stays
    in its slice; the ``size // 2`` edge rows of each slice are recomputed
    from blocks ``[edge row x h, rows 0 .. 2h - 1]`` (and the mirror at the
    bottom) stacked into one more tall image, where their window sees only
    their own block.
    """
    n, ny, nx = src.shape
    h = size // 2
    cv2.medianBlur(src.reshape(n * ny, nx), size, dst=dst.reshape(n * ny, nx))
    top = np.empty((n, 3 * h, nx), src.dtype)
    top[:, :h] = src[:, :1]
    top[:, h:] = src[:, : 2 * h]
    bot = np.empty((n, 3 * h, nx), src.dtype)
    bot[:, : 2 * h] = src[:, ny - 2 * h :]
    bot[:, 2 * h :] = src[:, ny - 1 :]
    ft = cv2.medianBlur(top.reshape(n * 3 * h, nx), size).reshape(n, 3 * h, nx)
    fb = cv2.medianBlur(bot.reshape(n * 3 * h, nx), size).reshape(n, 3 * h, nx)
    dst[:, :h] = ft[:, h : 2 * h]
    dst[:, ny - h :] = fb[:, h : 2 * h]
    return dst


def tall_ok(shape, dtype: np.dtype, size: int) -> bool:
    """Whether :func:`median_tall` applies (OpenCV dtype, slices tall enough)."""
    return size > 1 and _cv2_ok(np.dtype(dtype), size) and shape[-2] >= 2 * size


def map_slices(func, volume: np.ndarray, out: np.ndarray, threads: int) -> np.ndarray:
    """Apply ``func(slice) -> slice`` to every z-slice of ``volume`` into ``out`` in threads.

    Each thread gets one contiguous run of slices (one task per slice costs
    more than a 3x3 median of a 400 x 400 slice: measured 4x slower).
    """

    def run(ix):
        for k in ix:
            out[k] = func(volume[k])

    for_slice_runs(run, len(volume), threads)
    return out


def for_slice_runs(run, nz: int, threads: int, *, chunk: int | None = None) -> None:
    """Call ``run(range)`` on runs of ``range(nz)`` in ``threads`` parallel threads.

    ``chunk`` None: ``threads`` equal contiguous runs, one per thread. With
    ``chunk``: runs of ``chunk`` slices that the threads take in turn as they
    finish (balances the load when another process takes one of the cores).
    Every slice is done once either way, so the results do not depend on it.
    """
    n = max(1, min(int(threads), nz))
    if n <= 1:
        run(range(nz))
        return
    if chunk is None:
        bounds = np.linspace(0, nz, n + 1).round().astype(int)
        runs = [range(bounds[i], bounds[i + 1]) for i in range(n)]
    else:
        c = max(1, int(chunk))
        runs = [range(a, min(a + c, nz)) for a in range(0, nz, c)]
    with ThreadPoolExecutor(max_workers=n) as ex:
        list(ex.map(run, runs))


def median(
    volume: np.ndarray,
    size: int = 3,
    *,
    mode: str = "per-slice",
    out: np.ndarray | None = None,
    threads: int | None = None,
) -> np.ndarray:
    """Median-filter a stack with a square (per slice) or cubic (3-D) window.

    Parameters
    ----------
    volume : (Z, Y, X) ndarray of uint8, uint16 or float
        Grey stack.
    size : int
        Window side in voxels (odd; 1 is a copy). The study used 3.
    mode : {"per-slice", "3d"}
        ``"per-slice"`` filters each z-slice with a ``size x size`` window
        (slices independent: streaming needs no halo); ``"3d"`` uses a
        ``size**3`` cube (needs a halo of ``size // 2`` slices).
    out : (Z, Y, X) ndarray, optional
        Preallocated output of the same shape and dtype.
    threads : int, optional
        Worker threads for the per-slice mode (default: available CPUs, <= 8).

    Returns
    -------
    (Z, Y, X) ndarray, same dtype as ``volume``
        Edges are handled by replicating the border voxels.

    Examples
    --------
    >>> import numpy as np
    >>> v = np.zeros((1, 5, 5), np.uint8); v[0, 2, 2] = 255   # salt noise
    >>> int(median(v, 3).max())
    0
    """
    vol = check_volume(volume)
    k = _check_size(size)
    if mode not in _MODES:
        raise InputError(f"median mode must be one of {_MODES}, got {mode!r}")
    if out is None:
        out = np.empty_like(vol)
    elif out.shape != vol.shape or out.dtype != vol.dtype:
        raise InputError(f"out must have shape {vol.shape} and dtype {vol.dtype}, got {out.shape} {out.dtype}")
    if mode == "3d" and k > 1:
        ndi.median_filter(vol, size=k, mode="nearest", output=out)
        return out
    nthr = default_threads() if threads is None else max(1, int(threads))
    if tall_ok(vol.shape, vol.dtype, k) and out.flags.c_contiguous:
        src = np.ascontiguousarray(vol)

        def run(ix):
            if len(ix):
                median_tall(src[ix.start : ix.stop], k, out[ix.start : ix.stop])

        for_slice_runs(run, len(vol), nthr)
        return out
    if not _cv2_ok(vol.dtype, k) and k > 1:
        logger.debug("median: %s size %d has no OpenCV path, using scipy", vol.dtype, k)
    return map_slices(lambda s: median_slice(s, k), vol, out, nthr)
