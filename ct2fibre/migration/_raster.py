"""The yarn centreline of a fibre set measured like a scan: rasterise the fibres, then ``centreline``.

The ``migration`` stage measures Hearle's ``Y = (r/R)²`` against the yarn profile of
``ct2fibre centreline`` (trimmed centroid of the fibre area and the radius holding 95 % of it,
per slice). A solver frame has no scan, only fibre centrelines; :func:`yarn_from_fibres`
paints each fibre's circular cross-section into binary slices at the chosen heights and runs
the very same per-slice statistics (:func:`ct2fibre.centreline.slice_statistics` and
:func:`~ct2fibre.centreline.yarn_from_statistics`), so a deformed frame gets the yarn radius
definition of the stage.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from .._shared.types import Yarn
from ..centreline._kernels import CX as _CX
from ..centreline._kernels import CY as _CY
from ._kernels import _paint_discs

__all__ = ["yarn_from_fibres", "fibre_sections"]


def fibre_sections(points_um: np.ndarray, fibre_start: np.ndarray, z_um: np.ndarray):
    """Where each fibre's polyline crosses the planes ``z = z_um[k]`` (linear between points).

    Parameters
    ----------
    points_um : (P, 3) float64
        Fibre points; fibre f owns ``points_um[fibre_start[f]:fibre_start[f+1]]``, ordered along it.
    fibre_start : (F+1,) int64
        CSR offsets.
    z_um : (Z,) float64
        Strictly increasing plane heights.

    Returns
    -------
    k : (S,) int64
        Plane index of each section.
    xy_um : (S, 2) float64
        Section centre.
    fibre : (S,) int64
        Fibre index.
    """
    p = np.asarray(points_um, np.float64)
    start = np.asarray(fibre_start, np.int64)
    z = np.asarray(z_um, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points_um must have shape (P, 3), got {p.shape}")
    if z.ndim != 1 or z.size < 1 or np.any(np.diff(z) <= 0):
        raise InputError("z_um must be strictly increasing plane heights")
    counts = np.diff(start)
    seg_fibre = np.repeat(np.arange(start.size - 1), np.maximum(counts - 1, 0))
    last = np.zeros(len(p) + 1, bool)
    last[start[1:][counts > 0] - 1] = True  # a point that ends a fibre starts no segment
    a = np.flatnonzero(~last[: len(p)])
    za, zb = p[a, 2], p[a + 1, 2]
    lo, hi = np.minimum(za, zb), np.maximum(za, zb)
    # planes in [lo, hi); the fibre's last segment also takes a plane at hi (each plane once)
    k0 = np.searchsorted(z, lo, side="left")
    k1 = np.where(last[a + 1] & (zb >= za), np.searchsorted(z, hi, side="right"), np.searchsorted(z, hi, side="left"))
    n = np.maximum(k1 - k0, 0)
    seg = np.repeat(np.arange(a.size), n)
    k = np.repeat(k0, n) + (np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n))
    dz = (zb - za)[seg]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(dz != 0, (z[k] - za[seg]) / dz, 0.0)
    xy = p[a[seg], :2] + t[:, None] * (p[a[seg] + 1, :2] - p[a[seg], :2])
    return k.astype(np.int64), xy, seg_fibre[seg]


def yarn_from_fibres(
    points_um: np.ndarray,
    fibre_start: np.ndarray,
    radius_um: np.ndarray,
    z_um: np.ndarray,
    *,
    pixel_um: float = 1.0,
    quantile: float = 0.95,
    trim: float = 1.5,
    n_iter: int = 5,
    min_area_px: float = 20,
    min_area_fraction: float = 0.05,
    smooth_um: float | None = None,
    slab: int = 64,
) -> Yarn:
    """Yarn centre and radius per plane, measured as ``ct2fibre centreline`` measures a scan.

    Each fibre is a circular cross-section of its radius about its centreline; the sections in
    each plane ``z_um[k]`` are painted into a binary slice of ``pixel_um`` pixels and the
    centreline's per-slice statistics give the centre (trimmed centroid of the fibre area) and
    the radius holding ``quantile`` of the fibre area; ``smooth_um`` smooths both along z
    (:func:`ct2fibre.centreline.smooth_yarn`).

    Parameters
    ----------
    points_um : (P, 3) float64
        Fibre points (μm), yarn axis along z.
    fibre_start : (F+1,) int64
        CSR offsets of the fibres in ``points_um``.
    radius_um : (F,) float64
        Fibre radius (μm).
    z_um : (Z,) float64
        Plane heights (μm), strictly increasing.
    pixel_um : float, keyword-only
        Pixel size of the painted slices (μm; the scan's voxel size reproduces its pixel grid).
    quantile, trim, n_iter, min_area_px, min_area_fraction, smooth_um
        As in :func:`ct2fibre.centreline.yarn_centreline` (same defaults; areas in pixels).
    slab : int, keyword-only
        Planes painted at a time (memory: ``slab`` slices of the yarn's bounding box).

    Returns
    -------
    Yarn
        One row per plane (``valid`` False where the painted area is too small).
    """
    from ..centreline import slice_statistics, smooth_yarn, yarn_from_statistics

    pix = float(pixel_um)
    if not (np.isfinite(pix) and pix > 0):
        raise InputError(f"pixel_um must be a positive length in μm, got {pixel_um!r}")
    rad = np.asarray(radius_um, np.float64).ravel()
    start = np.asarray(fibre_start, np.int64).ravel()
    if rad.size != start.size - 1:
        raise InputError(f"radius_um needs one value per fibre ({start.size - 1}), got {rad.size}")
    if not np.all(np.isfinite(rad) & (rad > 0)):
        raise InputError("radius_um must be positive and finite")
    z = np.asarray(z_um, np.float64).ravel()
    k, xy, fib = fibre_sections(points_um, start, z)
    r_px = rad[fib] / pix
    pad = float(rad.max()) + 2 * pix
    order = np.argsort(k, kind="stable")
    k, xy, r_px = k[order], xy[order], r_px[order]
    bounds = np.searchsorted(k, np.arange(0, z.size + slab, slab))
    stats = []
    for j, s0 in enumerate(range(0, z.size, slab)):
        n = min(slab, z.size - s0)
        a, b = bounds[j], bounds[j + 1]
        if b > a:
            # the slab's own box; pixel centres on multiples of pixel_um, like a scan's grid (col · voxel)
            i0 = np.floor((xy[a:b].min(axis=0) - pad) / pix)
            i1 = np.ceil((xy[a:b].max(axis=0) + pad) / pix)
        else:
            i0 = i1 = np.zeros(2)
        nx, ny = int(i1[0] - i0[0]) + 1, int(i1[1] - i0[1]) + 1
        m = np.zeros((n, ny, nx), np.uint8)
        _paint_discs(m, k[a:b] - s0, xy[a:b, 1] / pix - i0[1], xy[a:b, 0] / pix - i0[0], r_px[a:b])
        st = slice_statistics(m, quantile=quantile, trim=trim, n_iter=n_iter, min_area_px=min_area_px, threads=1)
        st[:, _CY] += i0[1]
        st[:, _CX] += i0[0]
        stats.append(st)
    st = np.concatenate(stats) if stats else np.empty((0, 5))
    y = yarn_from_statistics(st, voxel_um=pix, radius="quantile", min_area_fraction=min_area_fraction)
    yarn = Yarn(z.copy(), y.x_um, y.y_um, y.radius_um, y.valid, dict(y.attrs))
    if smooth_um:
        yarn = smooth_yarn(yarn, smooth_um)
    return yarn
