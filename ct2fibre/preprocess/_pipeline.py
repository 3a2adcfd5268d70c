"""Median -> threshold -> watershed on whole arrays, z-slab streams and dask arrays.

All three paths share :func:`_process_block`, the same threshold sample
(:func:`._threshold.sample_indices`) and the same per-slice labelling, so they
give voxel-for-voxel the same mask.

Per-slice mode (the study's, the default): the Otsu threshold comes from
the median of the sampled slices only; then each of ``threads`` threads
takes runs of 8 slices in turn, does the fused median + threshold
(:mod:`._kernels_threshold`, one pass) and floods each slice
(:mod:`._kernels`), cutting the watershed lines from the mask in place. All
kernels release the GIL, so the median of some slices overlaps the flooding
of others, no pass over the whole stack is serial, and no int32 labels stack
is allocated unless labels are asked for. Measured on the 160 x 360 x 360
benchmark stack: ~50 MVoxel per CPU-second (the flood is ~90 % of it);
2 threads on 2 idle cores 98 MVoxel/s wall, 1.89x one thread, the same
voxels (tested).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._shared.errors import InputError
from .._shared.validation import check_volume
from ._median import _check_size, _MODES, default_threads, for_slice_runs, median, median_slice, median_tall, tall_ok
from ._threshold import apply_threshold, fused_ok, grey_histogram, median_threshold, otsu_from_histogram, sample_indices
from ._watershed import _check_h, _watershed_into, separate_fibres, watershed_slice

__all__ = [
    "PreprocessResult",
    "compute_threshold",
    "preprocess",
    "iter_preprocess",
    "preprocess_to_tiff",
    "preprocess_dask",
]

logger = logging.getLogger(__name__)


@dataclass
class PreprocessResult:
    """Output of :func:`preprocess`.

    Attributes
    ----------
    mask : (Z, Y, X) ndarray of bool
        Fibre voxels, with the watershed lines removed when ``watershed``.
    labels : (Z, Y, X) ndarray of int32 or None
        Per-slice fibre labels 1..n_k (0 background and lines), when asked.
    threshold : float
        Grey value used: fibre is ``median-filtered value > threshold``.
    """

    mask: np.ndarray
    labels: np.ndarray | None
    threshold: float


def _halo(size: int, mode: str) -> int:
    return size // 2 if mode == "3d" else 0


def _check_opts(median_size, median_mode, h_px, watershed) -> tuple[int, str, float]:
    k = _check_size(median_size)
    if median_mode not in _MODES:
        raise InputError(f"median mode must be one of {_MODES}, got {median_mode!r}")
    h = _check_h(h_px) if watershed else float(h_px)
    return k, median_mode, h


def _check_grey(dtype) -> None:
    dt = np.dtype(dtype)
    if not (np.issubdtype(dt, np.integer) or np.issubdtype(dt, np.floating) or dt == np.bool_):
        raise InputError(f"volume dtype {dt} is not a grey image (need integer or float)")


def compute_threshold(
    volume,
    *,
    median_size: int = 3,
    median_mode: str = "per-slice",
    sample: int | None = 64,
    threads: int | None = None,
) -> float:
    """Otsu threshold of the median-filtered stack from one global histogram.

    Parameters
    ----------
    volume : (Z, Y, X) array-like
        ndarray, :class:`ct2fibre.io.Volume`, zarr or dask array (anything
        sliceable along z); only the sampled slices (plus the 3-D median halo)
        are read.
    median_size, median_mode
        As in :func:`preprocess` (the threshold is taken after the median).
    sample : int or None
        Number of evenly spread slices in the histogram (None: all slices).

    Returns
    -------
    float
        Threshold; fibre voxels are ``value > threshold``.
    """
    k, mode, _ = _check_opts(median_size, median_mode, 0.5, False)
    nz = int(volume.shape[0])
    idx = sample_indices(nz, sample)
    halo = _halo(k, mode)
    hist = None
    centres = None
    dtype = np.dtype(volume.dtype)
    floating = np.issubdtype(dtype, np.floating)
    chunks = []

    def filtered_blocks():
        if halo == 0:
            # slices are filtered independently: gather the sampled slices, one median call per 64
            for a in range(0, idx.size, 64):
                sel = idx[a : a + 64]
                if isinstance(volume, np.ndarray):
                    block = volume[sel]
                else:
                    block = np.stack([np.asarray(volume[int(i)]) for i in sel])
                yield median(block, k, mode=mode, threads=threads)
            return
        # 3-D: runs of consecutive sampled slices with their halo
        for run in np.split(idx, np.flatnonzero(np.diff(idx) != 1) + 1):
            for a in range(int(run[0]), int(run[-1]) + 1, 64):
                b = min(a + 64, int(run[-1]) + 1)
                lo, hi = max(0, a - halo), min(nz, b + halo)
                yield median(np.asarray(volume[lo:hi]), k, mode=mode, threads=threads)[a - lo : a - lo + (b - a)]

    for filt in filtered_blocks():
        if floating:
            chunks.append(filt.copy())
            continue
        c, x = grey_histogram(filt)
        if hist is None:
            hist, centres = c, x
        else:
            if c.size != hist.size or x[0] != centres[0]:  # generic integers: align ranges
                lo_v = min(x[0], centres[0])
                hi_v = max(x[-1], centres[-1])
                new = np.zeros(int(hi_v - lo_v) + 1, np.int64)
                new[int(centres[0] - lo_v) : int(centres[0] - lo_v) + hist.size] += hist
                new[int(x[0] - lo_v) : int(x[0] - lo_v) + c.size] += c
                hist, centres = new, np.arange(lo_v, hi_v + 1, dtype=np.float64)
            else:
                hist += c
    if floating:
        hist, centres = grey_histogram(np.concatenate(chunks))
    return otsu_from_histogram(hist, centres)


def _process_block(block, halo_lo, halo_hi, k, mode, thr, watershed, h, want_labels, threads):
    """Median + threshold (+ watershed) of a slab with halo; returns the core only."""
    if mode == "per-slice" or k == 1:
        return _process_slices(block[halo_lo : block.shape[0] - halo_hi], k, thr, watershed, h, want_labels, threads)
    filt = median(block, k, mode=mode, threads=threads)
    core = filt[halo_lo : filt.shape[0] - halo_hi]
    mask = apply_threshold(core, thr)
    labels = None
    if watershed:
        labels = separate_fibres(mask, h_px=h, threads=threads)
        mask = labels > 0
    else:
        mask = mask.view(np.bool_)
    return mask, (labels if want_labels else None)


_CHUNK = 64  # slices per OpenCV median call (one call per slice costs more than a 3x3 median; measured: 8 was slower)
_WS_CHUNK = 8  # slices per task with the watershed (~20 ms of work: load balance between threads)


def _median_chunk(src, k, dst):
    """Per-slice median of a C-contiguous run of slices into ``dst`` (identical to :func:`median_slice`)."""
    if tall_ok(src.shape, src.dtype, k):
        median_tall(src, k, dst)
    else:
        for i in range(src.shape[0]):
            dst[i] = median_slice(src[i], k)


def _process_slices(block, k, thr, watershed, h, want_labels, threads):
    """Per-slice median -> threshold (-> watershed), the threads taking runs of slices.

    Integer stacks go through the fused median-threshold kernel
    (:func:`._threshold.median_threshold`, one pass, no filtered copy); other
    dtypes through an OpenCV median of a few slices at a time
    (:func:`._median.median_tall`) thresholded while in cache. With the
    watershed each thresholded slice is labelled in the same thread and its
    separating lines cut from the mask, so the median of some slices runs
    while others are flooded and no pass over the whole stack remains. The
    result is identical to the unfused steps and to ``threads=1``.
    """
    nthr = default_threads() if threads is None else max(1, int(threads))
    src = np.ascontiguousarray(block)
    nz = src.shape[0]
    mask = np.empty(src.shape, np.uint8)
    labels = np.empty(src.shape, np.int32) if watershed and want_labels else None
    fused = k > 1 and fused_ok(src.dtype, k)
    step = _WS_CHUNK if watershed else _CHUNK

    def run(ix):
        if not len(ix):
            return
        tmp = None if fused or k == 1 else np.empty((min(step, len(ix)),) + src.shape[1:], src.dtype)
        for a in range(ix.start, ix.stop, step):
            b = min(a + step, ix.stop)
            if fused:
                median_threshold(src[a:b], k, thr, mask[a:b])
            else:
                f = src[a:b] if k == 1 else tmp[: b - a]
                if k > 1:
                    _median_chunk(src[a:b], k, f)
                apply_threshold(f, thr, out=mask[a:b])
            if watershed:
                for i in range(a, b):
                    _watershed_into(mask[i], h, None if labels is None else labels[i], cut_lines=True)

    # with the watershed, runs of _WS_CHUNK slices are handed out as threads finish
    for_slice_runs(run, nz, nthr, chunk=_WS_CHUNK if watershed else None)
    return mask.view(np.bool_), labels


def _process_filtered(filt, thr, watershed, h, want_labels, threads):
    """Threshold (+ watershed) of an already median-filtered stack."""
    mask = apply_threshold(filt, thr)
    if not watershed:
        return mask.view(np.bool_), None
    labels = separate_fibres(mask, h_px=h, threads=threads)
    return labels > 0, (labels if want_labels else None)


def _otsu_of_sample(filt, sample) -> float:
    """Otsu threshold of the sampled slices of a filtered stack (same as :func:`compute_threshold`)."""
    idx = sample_indices(filt.shape[0], sample)
    sub = filt if idx.size == filt.shape[0] else filt[idx]
    return otsu_from_histogram(*grey_histogram(sub))


def preprocess(
    volume: np.ndarray,
    *,
    median_size: int = 3,
    median_mode: str = "per-slice",
    threshold: float | None = None,
    threshold_sample: int | None = 64,
    watershed: bool = True,
    h_px: float = 0.5,
    labels: bool = False,
    threads: int | None = None,
) -> PreprocessResult:
    """Fibre mask of an in-memory grey stack: median, global threshold, watershed.

    Parameters
    ----------
    volume : (Z, Y, X) ndarray of uint8, uint16 or float
        Grey stack (fibres bright).
    median_size : int
        Median window in voxels (odd; 1 = no filter). Study: 3.
    median_mode : {"per-slice", "3d"}
        2-D median per slice (the study's way) or a 3-D cube.
    threshold : float, optional
        Manual grey threshold (fibre = value > threshold); default Otsu on a
        histogram of ``threshold_sample`` evenly spread, median-filtered slices.
    threshold_sample : int or None
        Slices in the Otsu histogram (None: all).
    watershed : bool
        Split touching fibres per slice (ImageJ "Watershed"-like lines).
    h_px : float
        Watershed tolerance (px of the distance map), see
        :func:`~ct2fibre.preprocess.watershed_slice`.
    labels : bool
        Also return the per-slice labels.
    threads : int, optional
        Worker threads (default: available CPUs, <= 8).

    Returns
    -------
    PreprocessResult

    Examples
    --------
    >>> import numpy as np, cv2
    >>> v = np.full((2, 24, 32), 40, np.uint8)
    >>> for k in range(2):
    ...     _ = cv2.circle(v[k], (10, 12), 6, 200, -1); _ = cv2.circle(v[k], (21, 12), 6, 200, -1)
    >>> r = preprocess(v, labels=True)
    >>> [int(r.labels[k].max()) for k in range(2)]    # two fibres per slice
    [2, 2]
    """
    vol = check_volume(volume)
    _check_grey(vol.dtype)
    k, mode, h = _check_opts(median_size, median_mode, h_px, watershed)
    if mode == "3d" and k > 1 and (threshold is None or (isinstance(threshold, str) and threshold.lower() == "otsu")):
        # the slow 3-D median is needed for the whole stack anyway: take the
        # Otsu sample from it (the same slices and values compute_threshold
        # would filter again). Per slice, the sample's median is cheap and the
        # fused median-threshold pass then needs no filtered copy of the stack.
        sample_indices(vol.shape[0], threshold_sample)  # validates the sample size
        filt = median(vol, k, mode=mode, threads=threads)
        thr = _otsu_of_sample(filt, threshold_sample)
        logger.info("Otsu threshold %g", thr)
        mask, lab = _process_filtered(filt, thr, watershed, h, labels, threads)
        return PreprocessResult(mask, lab, thr)
    thr = _resolve_threshold(vol, threshold, k, mode, threshold_sample, threads)
    mask, lab = _process_block(vol, 0, 0, k, mode, thr, watershed, h, labels, threads)
    return PreprocessResult(mask, lab, thr)


def _resolve_threshold(vol, threshold, k, mode, sample, threads) -> float:
    if threshold is None or (isinstance(threshold, str) and threshold.lower() == "otsu"):
        thr = compute_threshold(vol, median_size=k, median_mode=mode, sample=sample, threads=threads)
        logger.info("Otsu threshold %g", thr)
        return thr
    try:
        thr = float(threshold)
    except (TypeError, ValueError):
        raise InputError(f"threshold must be a grey value or 'otsu', got {threshold!r}") from None
    if not math.isfinite(thr):
        raise InputError(f"threshold must be finite, got {threshold!r}")
    return thr


def iter_preprocess(
    volume,
    *,
    slab: int = 64,
    median_size: int = 3,
    median_mode: str = "per-slice",
    threshold: float | None = None,
    threshold_sample: int | None = 64,
    watershed: bool = True,
    h_px: float = 0.5,
    labels: bool = False,
    threads: int | None = None,
) -> tuple[float, Iterator[tuple[int, np.ndarray, np.ndarray | None]]]:
    """Stream :func:`preprocess` over z-slabs with the halo the median needs.

    Parameters
    ----------
    volume : (Z, Y, X) array-like
        ndarray, memmap, :class:`ct2fibre.io.Volume`, zarr array; read one
        slab (+ halo) at a time, so memory is bounded by ``slab``.
    slab : int
        Core slices per slab.
    Other parameters
        As in :func:`preprocess`.

    Returns
    -------
    threshold : float
        The grey threshold (computed first, from the slice sample).
    slabs : iterator of (z0, mask, labels)
        ``mask`` (z, Y, X) bool for slices ``z0 .. z0 + z``; ``labels`` int32 or None.
    """
    if len(volume.shape) != 3:
        raise InputError(f"volume must be 3-D (Z, Y, X), got shape {tuple(volume.shape)}")
    _check_grey(volume.dtype)
    k, mode, h = _check_opts(median_size, median_mode, h_px, watershed)
    slab = int(slab)
    if slab < 1:
        raise InputError(f"slab must be >= 1 slice, got {slab}")
    thr = _resolve_threshold(volume, threshold, k, mode, threshold_sample, threads)
    halo = _halo(k, mode)
    from ..io import iter_slabs

    def gen():
        for s in iter_slabs(volume, slab=slab, halo=halo):
            block = np.asarray(s.data)
            m, lab = _process_block(block, s.halo_lo, s.halo_hi, k, mode, thr, watershed, h, labels, threads)
            yield s.z0, m, lab

    return thr, gen()


def preprocess_to_tiff(
    src,
    out: str | os.PathLike,
    *,
    voxel_um: float | None = None,
    labels_out: str | os.PathLike | None = None,
    slab: int = 64,
    progress: Callable[[int], None] | None = None,
    **options,
) -> float:
    """Preprocess a TIFF stack (or array-like) slab by slab into a mask BigTIFF.

    Parameters
    ----------
    src : path or (Z, Y, X) array-like
        Input grey stack; a path is opened lazily with :func:`ct2fibre.io.open_volume`.
    out : path
        Mask TIFF (uint8, 255 = fibre, 0 = background and watershed lines),
        written atomically with the input's voxel size.
    voxel_um : float, optional
        Voxel size override (required for an array without metadata).
    labels_out : path, optional
        Also write the per-slice labels (uint16, numbered 1..n in each slice),
        in a second pass over the input.
    slab : int
        Slices per slab; peak memory ~ a few slabs.
    progress : callable, optional
        Called with the number of slices finished after each slab.
    **options
        Passed to :func:`iter_preprocess`.

    Returns
    -------
    float
        The threshold used.
    """
    from ..io import open_volume, write_volume

    close = None
    if isinstance(src, (str, os.PathLike)):
        vol = open_volume(src, voxel_um=voxel_um)
        close = vol.close
        vs = vol.voxel_um
    else:
        vol = src
        vs = voxel_um if voxel_um is not None else getattr(src, "voxel_um", None)
        if vs is None:
            raise InputError("voxel_um is needed to write the mask (no metadata on an array)")
    try:
        thr, slabs = iter_preprocess(vol, slab=slab, **options)
        shape = tuple(int(s) for s in vol.shape)

        def masks():
            for z0, m, _ in slabs:
                yield m.view(np.uint8) * np.uint8(255)
                if progress is not None:
                    progress(z0 + m.shape[0])

        write_volume(out, masks(), voxel_um=vs, shape=shape, dtype=np.uint8)
        if labels_out is not None:
            # a second pass (same threshold) keeps memory bounded with two outputs
            _, slabs2 = iter_preprocess(vol, slab=slab, labels=True, **{**options, "threshold": thr})

            def labs():
                for z0, _, lab in slabs2:
                    if lab.size and lab.max() > np.iinfo(np.uint16).max:
                        raise InputError(
                            f"slices {z0}..{z0 + len(lab) - 1} have more than 65535 fibre labels; "
                            "the labels TIFF is uint16 (is the threshold far too low?)"
                        )
                    yield lab.astype(np.uint16)

            write_volume(labels_out, labs(), voxel_um=vs, shape=shape, dtype=np.uint16)
        return thr
    finally:
        if close is not None:
            close()


def preprocess_dask(
    darr,
    *,
    median_size: int = 3,
    median_mode: str = "per-slice",
    threshold: float | None = None,
    threshold_sample: int | None = 64,
    watershed: bool = True,
    h_px: float = 0.5,
    labels: bool = False,
):
    """Lazy dask version of :func:`preprocess`: the same mask, chunk by chunk.

    Parameters
    ----------
    darr : (Z, Y, X) dask.array.Array
        Grey stack; it is rechunked to whole slices (z chunks only) and each
        chunk is processed with ``dask.array.map_overlap`` and a z halo of
        ``median_size // 2`` in the 3-D mode. The watershed runs per slice,
        so labels never need a global relabelling across chunks.
    Other parameters
        As in :func:`preprocess`. The Otsu threshold is computed eagerly from
        the slice sample (it is one number the graph needs).

    Returns
    -------
    result : dask.array.Array
        (Z, Y, X) bool mask, or int32 per-slice labels when ``labels``.
    threshold : float
    """
    import dask.array as da

    if not isinstance(darr, da.Array):
        raise InputError(f"preprocess_dask needs a dask array, got {type(darr).__name__}")
    if darr.ndim != 3:
        raise InputError(f"volume must be 3-D (Z, Y, X), got shape {darr.shape}")
    _check_grey(darr.dtype)
    k, mode, h = _check_opts(median_size, median_mode, h_px, watershed)
    thr = _resolve_threshold(darr, threshold, k, mode, threshold_sample, None)
    halo = _halo(k, mode)
    arr = darr.rechunk({1: -1, 2: -1})
    if halo and min(arr.chunks[0]) < halo:
        arr = arr.rechunk({0: max(halo, max(arr.chunks[0]))})

    def block(b):
        # map_overlap with boundary="none" hands edge chunks without padding;
        # the 3-D median replicates edges exactly like the in-memory path.
        m, lab = _process_block(b, 0, 0, k, mode, thr, watershed, h, labels, 1)
        return lab if labels else m

    out_dtype = np.int32 if labels else np.bool_
    if halo:
        res = arr.map_overlap(block, depth={0: halo, 1: 0, 2: 0}, boundary="none", dtype=out_dtype, trim=True)
    else:
        res = arr.map_blocks(block, dtype=out_dtype)
    return res, thr
