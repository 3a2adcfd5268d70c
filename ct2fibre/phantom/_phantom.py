"""``make_phantom``: geometry + rendering + ground truth of one synthetic scan."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .._shared.errors import InputError
from .._shared.types import Fibre, Yarn
from ._geometry import build_geometry, overlap_stats
from ._params import PhantomParams, resolve_params
from ._render import iter_render, render_volume

__all__ = ["Phantom", "make_phantom", "iter_volume"]

logger = logging.getLogger(__name__)


@dataclass
class Phantom:
    """A synthetic CT scan of a yarn with its ground truth.

    Attributes
    ----------
    volume : (Z, Y, X) ndarray of uint8 or uint16, or None
        The rendered scan; voxel (k, i, j) has its centre at (x, y, z) =
        (j, i, k) × ``voxel_um``. None if made with ``render=False``.
    voxel_um : float
        Isotropic voxel size in μm.
    fibres : list of Fibre
        Truth centrelines: one point per slice each fibre crosses, (x, y, z)
        in μm in the volume frame, with ``radius_um``; a per-point ``hair``
        attribute (1 on hair fibres).
    yarn : Yarn
        Truth yarn centre (x, y) and design radius per slice, μm. ``x_um`` /
        ``y_um`` are the design axis (the centre of the disc the fibres are
        packed in, which the twist rotates about); extra columns
        ``design_axis_x_um`` / ``design_axis_y_um`` (the same, named),
        ``fibre_area_centroid_x_um`` / ``fibre_area_centroid_y_um`` (centroid
        of the fibre area in the slice: fibre centres weighted by their
        section pi r^2 / cos(tilt) -- the truth for an image centreline, see
        :mod:`ct2fibre.centreline`), ``fibre_centroid_x_um`` /
        ``fibre_centroid_y_um`` (unweighted mean of the fibre centres) and
        ``n_fibres`` (fibres present). With N fibres the centroid sits about
        2 px from the design axis (tiny, N ~ 20) and still ~1.7 px on the
        ring-spun preset (N ~ 270): a finite packing is never centred exactly.
    params : PhantomParams
        Every knob used.
    hair_ids : set of int
        ``fibre_id`` of the hair fibres (ends leaving the yarn body).
    seed : int
        The seed it was made from.
    stats : dict
        Measured properties: ``overlap_pair_share`` etc. (see
        :func:`ct2fibre.phantom.overlap_stats`), ``n_fibres``, ``n_free_ends``
        (fibre ends inside the volume), ``packing_fraction_measured``,
        ``geometry_s``, ``render_s``.
    """

    volume: np.ndarray | None
    voxel_um: float
    fibres: list[Fibre]
    yarn: Yarn
    params: PhantomParams
    hair_ids: set[int] = field(default_factory=set)
    seed: int = 0
    stats: dict = field(default_factory=dict)
    #: (points_vox, k0, k1, radius_vox) the volume was rendered from, so that scan segments
    #: can be re-rendered ("rescanned") with their own drift and noise.
    render_inputs: tuple | None = field(default=None, repr=False)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(Z, Y, X) of the volume (also without a rendered volume)."""
        p = self.params
        return (int(p.n_slices), int(p.height_px), int(p.width_px))

    def truth_sections_px(self) -> tuple[np.ndarray, np.ndarray]:
        """Truth fibre cross-sections per slice, in pixels (the input of
        :func:`ct2fibre.preprocess.separation_score`).

        Returns
        -------
        centres : (Z, F, 2) float64
            Centre (row, col) of fibre f in slice z [px]; NaN where the fibre is absent.
        radius : (F,) float64
            Median radius of each fibre [px].
        """
        vs, nz = self.voxel_um, self.shape[0]
        c = np.full((nz, len(self.fibres), 2), np.nan)
        r = np.zeros(len(self.fibres))
        for i, f in enumerate(self.fibres):
            k = np.round(f.points_um[:, 2] / vs).astype(int)
            ok = (k >= 0) & (k < nz)
            c[k[ok], i, 0] = f.points_um[ok, 1] / vs
            c[k[ok], i, 1] = f.points_um[ok, 0] / vs
            r[i] = np.median(f.radius_um) / vs
        return c, r


def make_phantom(
    preset: str = "tiny",
    *,
    seed: int = 0,
    render: bool = True,
    progress: Callable[[int, int], None] | None = None,
    **overrides,
) -> Phantom:
    """Make a synthetic scan of a staple yarn (or an SVE) with ground truth.

    Parameters
    ----------
    preset : {"tiny", "ring-spun", "sve"}
        Named parameter set from :data:`PRESETS`.
    seed : int
        Everything (packing, staple lengths, hairs, noise) is deterministic
        from the seed.
    render : bool
        Render the CT volume (default). False: geometry and truth only
        (``volume`` is None) — what a simulation scene needs, at a fraction
        of the time and memory (the ring-spun volume is 300 MB).
    progress : callable(done, total), optional
        Rendering progress in slices (for a CLI bar).
    **overrides
        Any :class:`PhantomParams` field, e.g. ``n_slices=100``,
        ``noise_sigma=0``.

    Returns
    -------
    Phantom

    Raises
    ------
    InputError
        Unknown preset or parameter, or a parameter out of range.

    Examples
    --------
    >>> ph = make_phantom("tiny", seed=1, n_slices=40)
    >>> ph.volume.shape, ph.volume.dtype.name
    ((40, 100, 100), 'uint8')
    >>> ph.stats["overlapping_pairs"]  # fibre pairs closer than one diameter
    0
    """
    try:
        seed = int(seed)
    except (TypeError, ValueError):
        raise InputError(f"seed must be an integer, got {seed!r}") from None
    p = resolve_params(preset, overrides)
    return _make(p, seed, progress, render=bool(render))


def _make(p: PhantomParams, seed: int, progress=None, *, render: bool = True) -> Phantom:
    t0 = time.perf_counter()
    g = build_geometry(p, seed)
    v = p.voxel_um
    nz = p.n_slices
    lo, hi = g.pad, g.pad + nz - 1
    # truth = fibres with >= 2 points inside the volume
    a = np.maximum(g.k0, lo)
    b = np.minimum(g.k1, hi)
    keep = np.flatnonzero(b - a >= 1)
    P = g.points_um[keep]
    k0, k1, rad, hair = g.k0[keep], g.k1[keep], g.radius_um[keep], g.hair[keep]
    a, b = a[keep], b[keep]
    fibres: list[Fibre] = []
    hair_ids: set[int] = set()
    for fid in range(len(keep)):
        pts = P[fid, a[fid]:b[fid] + 1]
        n = len(pts)
        fibres.append(Fibre(fid, pts.copy(), np.full(n, rad[fid]),
                            {"hair": np.full(n, int(hair[fid]), np.int64)}))
        if hair[fid]:
            hair_ids.add(fid)
    # free ends: fibre ends strictly inside the volume (not at its first/last slice)
    n_free = int(np.sum((k0 > lo) & (k0 <= hi)) + np.sum((k1 < hi) & (k1 >= lo)))
    ov = overlap_stats(P[:, lo:hi + 1], a - lo, b - lo, rad)
    t_geom = time.perf_counter() - t0

    # yarn truth
    zs = np.arange(nz) * v
    axis = g.axis_um[lo:hi + 1]
    inside = P[:, lo:hi + 1]  # (F, Z, 3), NaN where absent
    present = np.isfinite(inside[:, :, 0])
    cnt = present.sum(axis=0)
    with np.errstate(invalid="ignore"):
        cxm = np.where(cnt > 0, np.nansum(inside[:, :, 0], axis=0) / np.maximum(cnt, 1), np.nan)
        cym = np.where(cnt > 0, np.nansum(inside[:, :, 1], axis=0) / np.maximum(cnt, 1), np.nan)
    area = (present * (np.pi * rad[:, None] ** 2)).sum(axis=0)
    # fibre-area centroid: each fibre weighted by its section in the slice, the
    # ellipse pi r^2 / cos(tilt) of an inclined cylinder (what the centre of
    # mass of the fibre pixels measures)
    with np.errstate(invalid="ignore"):
        dxy = np.gradient(inside[:, :, :2], v, axis=1) if nz > 1 else np.zeros_like(inside[:, :, :2])
    sec = np.pi * rad[:, None] ** 2 * np.sqrt(1.0 + np.nan_to_num(np.sum(dxy**2, axis=2), nan=0.0))
    sec = np.where(present, sec, 0.0)
    wsum = sec.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        cxa = np.where(wsum > 0, np.nansum(inside[:, :, 0] * sec, axis=0) / wsum, np.nan)
        cya = np.where(wsum > 0, np.nansum(inside[:, :, 1] * sec, axis=0) / wsum, np.nan)
    yarn = Yarn(zs, axis[:, 0].copy(), axis[:, 1].copy(), np.full(nz, g.radius_yarn_um),
                attrs={"n_fibres": cnt.astype(np.int64), "fibre_centroid_x_um": cxm,
                       "fibre_centroid_y_um": cym,
                       "design_axis_x_um": axis[:, 0].copy(), "design_axis_y_um": axis[:, 1].copy(),
                       "fibre_area_centroid_x_um": cxa, "fibre_area_centroid_y_um": cya})

    t1 = time.perf_counter()
    Pv = P / v
    Pv[:, :, 2] = np.arange(P.shape[1])[None, :] - g.pad
    vol = render_volume(Pv, k0, k1, rad / v, p, seed=seed, progress=progress) if render else None
    t_render = time.perf_counter() - t1
    stats = dict(g.stats)
    stats.update(ov)
    stats.update({
        "n_fibres": len(fibres),
        "n_free_ends": n_free,
        "packing_fraction_measured": float(np.mean(area / (np.pi * g.radius_yarn_um**2))),
        "geometry_s": t_geom,
        "render_s": t_render,
    })
    logger.info("phantom: %d fibres, %d hairs, %d free ends, overlap share %.4f, %.2f s + %.2f s",
                len(fibres), len(hair_ids), n_free, ov["overlap_pair_share"], t_geom, t_render)
    return Phantom(vol, float(v), fibres, yarn, p, hair_ids, seed, stats,
                   render_inputs=(Pv, k0, k1, rad / v))


def iter_volume(phantom: Phantom):
    """Yield ``(z0, slab)`` z-slabs of the phantom's scan, rendering as it goes.

    For a phantom made with ``render=False`` this renders the volume slab by
    slab (memory: one slab of 32 slices), so study-length scans can be
    streamed to disk; the slabs equal the slices of the in-memory volume
    ``make_phantom(..., render=True)`` gives. With a rendered volume it just
    cuts that into slabs.
    """
    if phantom.volume is not None:
        for z0 in range(0, phantom.volume.shape[0], 32):
            yield z0, phantom.volume[z0:z0 + 32]
        return
    if phantom.render_inputs is None:
        raise InputError("the phantom carries no geometry to render (render_inputs is None)")
    P, k0, k1, rad = phantom.render_inputs
    yield from iter_render(P, k0, k1, rad, phantom.params, seed=phantom.seed)
