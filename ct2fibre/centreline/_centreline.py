"""Yarn centreline: per-slice centre of mass of the fibre area and a yarn radius.

Definitions (per z-slice, pixel units, then scaled by the voxel size):

- **centre** — the centroid of the fibre pixels (ImageJ "Measure" on the
  binary image), re-estimated ``n_iter`` times from the pixels within
  ``trim`` x sqrt(2) R_50 of the current centre (R_50 the median pixel
  radius, sqrt(2) R_50 the outline of a uniformly filled disc), so that hair
  fibres outside the yarn body do not pull it (``trim=0`` gives the plain
  centroid). Default 1.5: on the tiny phantom (20 fibres) the centre stays
  within 0.7-0.85 px RMS of the truth fibre-area centroid, like the plain
  centroid, while a trim of 1.1 cut into the ragged outline (1.3-1.9 px).
- **radius** (``radius="quantile"``, default) — R_q, the radius of the circle
  about the centre that holds the fraction ``quantile`` (0.95) of the fibre
  area; ``radius="area"`` gives the area-equivalent radius sqrt(A / pi) of
  the fibre area A (smaller than the yarn's outline by sqrt(packing)). Both
  are always stored (``radius_q_um``, ``radius_area_um`` columns).
- **truth and accuracy** — the centre estimates the centroid of the fibre
  area, so on phantoms its truth is ``fibre_area_centroid_x_um`` /
  ``fibre_area_centroid_y_um`` of ``yarn_true.csv`` (fibre centres weighted
  by their section pi r^2 / cos(tilt)), and the "< 1 voxel RMS" target
  refers to it. Measured (``benchmarks/bench_imaging.py --part centreline``):
  0.22 px RMS on a 120-slice crop of the ``ring-spun`` preset (~272 fibres per slice),
  0.50-0.56 px on ``tiny`` (14 fibres per slice), both unsmoothed (with a 25 μm
  Gaussian along z: 0.34 px and 1.09 px, the fibre centroid of a thin yarn
  changes faster along z than that window). The phantom's design
  axis (``x_um``, ``y_um``; the centre of the disc the fibres were packed
  in) is not what a centroid measures: a finite random packing is never
  centred on its disc, and the truth fibre-area centroid itself lies 2.0 px
  RMS from the design axis on that ring-spun crop (2.2 px on tiny), so every
  centroid is ~2 px from it. Neither smoothing nor the hair trim is the
  cause (on that crop both leave the design-axis error at 2.16 px). The outline
  does carry the design axis -- the minimum enclosing circle of the fibre
  pixels is 0.27 px from it on the hair-free crop -- but one hair moves
  that circle by many pixels (1.4-1.6 px RMS over the 960 slices with 4
  hairs even with a quantile trim), so it is not offered.
- **valid** — False where the fibre area is below ``min_area_px`` or below
  ``min_area_fraction`` of the median area of the measured slices (empty,
  nearly empty, or cut slices); such slices carry NaN and no division by
  zero happens.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.ndimage as ndi

from .._shared.errors import InputError
from .._shared.types import Yarn
from .._shared.validation import check_positive
from ._kernels import AREA, AREA_USED, CX, CY, NSTAT, RQ, _stack_stats

__all__ = [
    "slice_statistics",
    "yarn_from_statistics",
    "smooth_yarn",
    "yarn_centreline",
    "yarn_centreline_dask",
    "centreline_to_csv",
    "is_mask",
]

logger = logging.getLogger(__name__)

_RADIUS = ("quantile", "area")
_INPUT = ("auto", "mask", "grey")


def _threads(threads):
    if threads is not None:
        return max(1, int(threads))
    from ..preprocess._median import default_threads

    return default_threads()


def _check_stat_opts(quantile, trim, n_iter, min_area_px):
    q = float(quantile)
    if not 0 < q <= 1:
        raise InputError(f"quantile must be in (0, 1], got {quantile!r}")
    t = float(trim)
    if not np.isfinite(t) or t < 0:
        raise InputError(f"trim must be >= 0 (0 = plain centroid), got {trim!r}")
    n = int(n_iter)
    if n < 0:
        raise InputError(f"n_iter must be >= 0, got {n_iter!r}")
    mn = float(min_area_px)
    if not np.isfinite(mn) or mn < 0:
        raise InputError(f"min_area_px must be >= 0, got {min_area_px!r}")
    return q, t, n, max(mn, 1.0)


def slice_statistics(
    mask: np.ndarray,
    *,
    quantile: float = 0.95,
    trim: float = 1.5,
    n_iter: int = 5,
    min_area_px: float = 20,
    threads: int | None = None,
) -> np.ndarray:
    """Per-slice fibre area, centre and radial quantile of a binary stack.

    Parameters
    ----------
    mask : (Z, Y, X) ndarray of bool or integer
        Fibre voxels non-zero.
    quantile, trim, n_iter, min_area_px
        See the module docstring.

    Returns
    -------
    (Z, 5) ndarray of float64
        Columns: area (px), centre row, centre column (px), R_q (px), area
        used for the trimmed centre (px). NaN centre where the area is below
        ``min_area_px``.
    """
    m = np.asarray(mask)
    if m.ndim != 3:
        raise InputError(f"mask must be 3-D (Z, Y, X), got shape {m.shape}")
    if m.dtype == np.bool_:
        m = m.view(np.uint8)
    elif not np.issubdtype(m.dtype, np.integer):
        m = (m != 0).view(np.uint8)
    q, t, n, mn = _check_stat_opts(quantile, trim, n_iter, min_area_px)
    out = np.empty((m.shape[0], NSTAT), np.float64)
    nthr = min(_threads(threads), max(1, m.shape[0]))
    if nthr == 1:
        _stack_stats(m, q, t, n, mn, out)
        return out
    parts = np.array_split(np.arange(m.shape[0]), nthr)
    with ThreadPoolExecutor(max_workers=nthr) as ex:
        list(ex.map(lambda ix: _stack_stats(m[ix[0] : ix[-1] + 1], q, t, n, mn, out[ix[0] : ix[-1] + 1]) if ix.size else None, parts))
    return out


def yarn_from_statistics(
    stats: np.ndarray,
    *,
    voxel_um: float,
    z0: int = 0,
    radius: str = "quantile",
    min_area_fraction: float = 0.05,
    smooth_um: float | None = None,
) -> Yarn:
    """Turn :func:`slice_statistics` rows into a :class:`~ct2fibre.Yarn` in μm.

    Slice k has ``z_um = (z0 + k) * voxel_um``; centre ``x_um = col * voxel_um``,
    ``y_um = row * voxel_um`` (the volume frame of DESIGN.md).
    """
    vs = check_positive(voxel_um, "voxel_um", "μm")
    if radius not in _RADIUS:
        raise InputError(f"radius must be one of {_RADIUS}, got {radius!r}")
    st = np.asarray(stats, dtype=np.float64)
    if st.ndim != 2 or st.shape[1] != NSTAT:
        raise InputError(f"stats must have shape (Z, {NSTAT}), got {st.shape}")
    area = st[:, AREA]
    valid = np.isfinite(st[:, CY])
    if valid.any() and min_area_fraction > 0:
        med = float(np.median(area[valid]))
        valid &= area >= min_area_fraction * med
    nz = st.shape[0]
    z = (z0 + np.arange(nz)) * vs
    nan = np.full(nz, np.nan)
    x = np.where(valid, st[:, CX] * vs, nan)
    y = np.where(valid, st[:, CY] * vs, nan)
    rq = np.where(valid, st[:, RQ] * vs, nan)
    ra = np.where(valid, np.sqrt(area / np.pi) * vs, nan)
    r = rq if radius == "quantile" else ra
    n_bad = int(nz - valid.sum())
    if n_bad:
        logger.warning("%d of %d slices have too little fibre area for a yarn centre (valid=0)", n_bad, nz)
    yarn = Yarn(
        z, x, y, r, valid,
        {"area_um2": area * vs * vs, "radius_q_um": rq, "radius_area_um": ra},
    )
    if smooth_um:
        yarn = smooth_yarn(yarn, smooth_um)
    return yarn


def smooth_yarn(yarn: Yarn, sigma_um: float) -> Yarn:
    """Gaussian smoothing of the centre and radius along z, ignoring invalid slices.

    A normalised convolution: invalid slices neither contribute nor receive
    values (they stay NaN). ``sigma_um`` is the Gaussian's standard deviation
    along z in μm.
    """
    s = check_positive(sigma_um, "smoothing sigma", "μm")
    if len(yarn) < 2:
        return yarn
    dz = float(np.median(np.diff(yarn.z_um)))
    sig = s / dz if dz > 0 else s
    w = yarn.valid.astype(np.float64)
    wf = ndi.gaussian_filter1d(w, sig, mode="nearest")

    def sm(v):
        vv = np.where(yarn.valid, v, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = ndi.gaussian_filter1d(vv, sig, mode="nearest") / wf
        return np.where(yarn.valid, r, np.nan)

    attrs = dict(yarn.attrs)
    return Yarn(yarn.z_um.copy(), sm(yarn.x_um), sm(yarn.y_um), sm(yarn.radius_um), yarn.valid.copy(), attrs)


def is_mask(volume) -> bool:
    """True when ``volume`` looks binary: bool, or at most two values with 0 among them.

    Only the first, middle and last slices are inspected.
    """
    if np.dtype(volume.dtype) == np.bool_:
        return True
    nz = int(volume.shape[0])
    vals = set()
    for k in sorted({0, nz // 2, nz - 1}):
        vals.update(np.unique(np.asarray(volume[k])).tolist())
        if len(vals) > 2:
            return False
    return 0 in vals or len(vals) == 1 and next(iter(vals)) == 0


def yarn_centreline(
    volume,
    *,
    voxel_um: float | None = None,
    input: str = "auto",
    slab: int = 64,
    quantile: float = 0.95,
    radius: str = "quantile",
    trim: float = 1.5,
    n_iter: int = 5,
    min_area_px: float = 20,
    min_area_fraction: float = 0.05,
    smooth_um: float | None = None,
    preprocess: dict | None = None,
    threads: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> Yarn:
    """Yarn centre and radius per slice of a fibre mask or a grey stack, streamed in slabs.

    Parameters
    ----------
    volume : (Z, Y, X) array-like
        ndarray, memmap, :class:`ct2fibre.io.Volume` or zarr array; read one
        slab at a time.
    voxel_um : float, optional
        Voxel size in μm; default ``volume.voxel_um`` (a Volume's metadata).
    input : {"auto", "mask", "grey"}
        ``"grey"`` runs :func:`ct2fibre.preprocess.iter_preprocess` first
        (median + Otsu; no watershed unless ``preprocess={"watershed": True}``:
        the lines remove <1 % of the area and do not move the centroid);
        ``"auto"`` decides with :func:`is_mask`.
    slab : int
        Slices per slab.
    quantile, radius, trim, n_iter, min_area_px, min_area_fraction
        See the module docstring.
    smooth_um : float, optional
        Gaussian sigma along z (μm) for :func:`smooth_yarn`.
    preprocess : dict, optional
        Options for :func:`ct2fibre.preprocess.iter_preprocess` on grey input.

    Returns
    -------
    Yarn
        Per slice ``z_um, x_um, y_um, radius_um`` (μm), ``valid`` and the
        extra columns ``area_um2, radius_q_um, radius_area_um``.

    Examples
    --------
    >>> import numpy as np
    >>> m = np.zeros((3, 40, 40), bool); m[:, 10:21, 15:26] = True   # 11 x 11 px block
    >>> y = yarn_centreline(m, voxel_um=2.0)
    >>> float(y.x_um[0]), float(y.y_um[0])          # centre col 20, row 15, times 2 μm
    (40.0, 30.0)
    """
    vs = voxel_um if voxel_um is not None else getattr(volume, "voxel_um", None)
    if vs is None:
        raise InputError("voxel_um is needed (no voxel size on this input); pass voxel_um= or --voxel-size")
    vs = check_positive(vs, "voxel_um", "μm")
    if len(volume.shape) != 3:
        raise InputError(f"volume must be 3-D (Z, Y, X), got shape {tuple(volume.shape)}")
    if input not in _INPUT:
        raise InputError(f"input must be one of {_INPUT}, got {input!r}")
    if radius not in _RADIUS:
        raise InputError(f"radius must be one of {_RADIUS}, got {radius!r}")
    _check_stat_opts(quantile, trim, n_iter, min_area_px)
    grey = input == "grey" or (input == "auto" and not is_mask(volume))
    opts = dict(quantile=quantile, trim=trim, n_iter=n_iter, min_area_px=min_area_px, threads=threads)
    nz = int(volume.shape[0])
    stats = np.empty((nz, NSTAT), np.float64)
    if grey:
        from ..preprocess import iter_preprocess

        popts = {"watershed": False, **(preprocess or {})}
        thr, slabs = iter_preprocess(volume, slab=slab, threads=threads, **popts)
        logger.info("centreline: grey input, threshold %g", thr)
        for z0, m, _ in slabs:
            stats[z0 : z0 + m.shape[0]] = slice_statistics(m, **opts)
            if progress is not None:
                progress(z0 + m.shape[0])
    else:
        from ..io import iter_slabs

        for s in iter_slabs(volume, slab=int(slab)):
            stats[s.z0 : s.z1] = slice_statistics(np.asarray(s.data), **opts)
            if progress is not None:
                progress(s.z1)
    return yarn_from_statistics(
        stats, voxel_um=vs, radius=radius, min_area_fraction=min_area_fraction, smooth_um=smooth_um
    )


def yarn_centreline_dask(
    darr,
    *,
    voxel_um: float,
    input: str = "auto",
    quantile: float = 0.95,
    radius: str = "quantile",
    trim: float = 1.5,
    n_iter: int = 5,
    min_area_px: float = 20,
    min_area_fraction: float = 0.05,
    smooth_um: float | None = None,
    preprocess: dict | None = None,
) -> Yarn:
    """:func:`yarn_centreline` on a dask array: per-chunk statistics, gathered once.

    Runs on whatever scheduler is active (e.g. a ``dask.distributed``
    ``Client``); only the (Z, 5) statistics travel back. Grey input goes
    through :func:`ct2fibre.preprocess.preprocess_dask` first.
    """
    import dask.array as da

    if not isinstance(darr, da.Array):
        raise InputError(f"yarn_centreline_dask needs a dask array, got {type(darr).__name__}")
    if darr.ndim != 3:
        raise InputError(f"volume must be 3-D (Z, Y, X), got shape {darr.shape}")
    vs = check_positive(voxel_um, "voxel_um", "μm")
    q, t, n, mn = _check_stat_opts(quantile, trim, n_iter, min_area_px)
    if input not in _INPUT:
        raise InputError(f"input must be one of {_INPUT}, got {input!r}")
    grey = input == "grey" or (input == "auto" and not is_mask(darr))
    if grey:
        from ..preprocess import preprocess_dask

        mask, thr = preprocess_dask(darr, **{"watershed": False, **(preprocess or {})})
        logger.info("centreline (dask): grey input, threshold %g", thr)
    else:
        mask = darr
    mask = mask.rechunk({1: -1, 2: -1})

    def block(b):
        b = np.asarray(b)
        if b.dtype == np.bool_:
            b = b.view(np.uint8)
        elif not np.issubdtype(b.dtype, np.integer):
            b = (b != 0).view(np.uint8)
        out = np.empty((b.shape[0], NSTAT), np.float64)
        _stack_stats(np.ascontiguousarray(b), q, t, n, mn, out)
        return out

    stats = mask.map_blocks(block, drop_axis=2, chunks=(mask.chunks[0], (NSTAT,)), dtype=np.float64).compute()
    return yarn_from_statistics(
        stats, voxel_um=vs, radius=radius, min_area_fraction=min_area_fraction, smooth_um=smooth_um
    )


def centreline_to_csv(
    src,
    out: str | os.PathLike,
    *,
    voxel_um: float | None = None,
    **options,
) -> Yarn:
    """Yarn centreline of a TIFF stack (path) or array-like, written as a yarn CSV.

    ``options`` go to :func:`yarn_centreline`; the CSV follows the yarn CSV
    contract (``z_um,x_um,y_um,radius_um`` + ``valid`` and extra columns) and
    is written atomically.
    """
    from ..io import open_volume, write_yarn_csv

    if isinstance(src, (str, os.PathLike)):
        with open_volume(src, voxel_um=voxel_um) as vol:
            yarn = yarn_centreline(vol, **options)
    else:
        yarn = yarn_centreline(src, voxel_um=voxel_um, **options)
    write_yarn_csv(out, yarn)
    return yarn
