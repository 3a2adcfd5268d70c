"""Streaming tracker: cylinder correlation → trace correlation lines → fibre graph, slab by slab."""

from __future__ import annotations

import logging
import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from .._shared.errors import InputError
from .._shared.types import Fibre
from .._shared.validation import check_positive
from . import _kernels_graph as KG
from . import _kernels_trace as KT
from ._correlation import _Engine
from ._graph import build_fibre, suggest_fibre_radius_um
from ._params import TrackParams

__all__ = ["track_fibres", "TrackResult", "TrackWarning"]

logger = logging.getLogger(__name__)


#: below this many voxels per fibre diameter the tracker suggests a lower seed threshold
SMALL_FIBRE_VOX = 5.0


class TrackWarning(UserWarning):
    """Something about the data or parameters the user should know (tracking still ran)."""


@dataclass
class TrackResult:
    """Output of :func:`track_fibres`.

    Attributes
    ----------
    fibres : list of Fibre
        Centrelines (μm, one point per slice along the fibre, ordered by
        increasing z at the start), ``radius_um`` per point and the
        per-point column ``correlation`` (0–100).
    params : TrackParams
    voxel_um : float
    shape : (Z, Y, X) tuple of int
    stats : dict
        Counts (candidates, seeds, lines traced, dropped short), the data's
        median fibre radius in μm, run times per stage in s.
    warnings : list of str
        Messages also issued as :class:`TrackWarning`.
    """

    fibres: list[Fibre]
    params: TrackParams
    voxel_um: float
    shape: tuple[int, int, int]
    stats: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def _warn(result_warnings: list[str], msg: str) -> None:
    result_warnings.append(msg)
    logger.warning(msg)
    warnings.warn(msg, TrackWarning, stacklevel=3)


def _as_volume(volume, voxel_um):
    vs = voxel_um if voxel_um is not None else getattr(volume, "voxel_um", None)
    if vs is None:
        raise InputError("voxel_um is required (the array carries no voxel size)")
    vs = check_positive(vs, "voxel_um", "μm")
    shape = tuple(int(s) for s in getattr(volume, "shape", ()))
    if len(shape) != 3:
        raise InputError(f"volume must be 3-D (Z, Y, X), got shape {shape}")
    if min(shape) == 0:
        raise InputError(f"volume is empty (shape {shape})")
    return vs, shape


def track_fibres(
    volume,
    *,
    voxel_um: float | None = None,
    params: TrackParams | None = None,
    slab: int | None = None,
    memory_budget_mb: float = 1024.0,
    progress=None,
) -> TrackResult:
    """Track fibre centrelines in a grey-value stack (Avizo XFiber replacement).

    The stack is processed in z-slabs of ``slab`` slices with a halo of one
    search-cone length (plus the template's half length for the correlation),
    so memory is bounded by the slab size; candidates of the halo shared with
    the previous slab are reused; lines open at a slab's top border are
    continued from their tip in the next slab, so they do not break there.

    Steps per slab:

    1. **Cylinder correlation** (see :func:`cylinder_correlation`): grey values
       smoothed by ``smoothing_um``; candidate centres are the per-slice maxima
       of a short z-aligned cylinder correlation (≥ half the minimum
       continuation quality); at each the template is correlated over every
       orientation within ``orientation_cone_deg`` of z, ``angular_sampling_deg``
       apart, keeping the best correlation ``C`` (0–100), its orientation, and
       the sub-voxel centre from a parabola through the correlation at ±½ voxel.
    2. **Trace correlation lines**: seeds are candidates with ``C ≥
       min_seed_correlation`` in decreasing order; from each free seed the line
       is traced both ways in the search cone (formulas in
       :mod:`ct2fibre.track._kernels_trace`): ``Q = C·((1−c) + c·a)`` with ``a``
       the direction agreement and ``c`` the direction coefficient; stop when
       ``Q < min_continuation_quality``; candidates within ``min_distance_um`` of
       a line are taken by it; a step may not jump a stretch of more than
       ``max_gap_um`` without candidates (staple-fibre ends); a stopped line is
       extended slice by slice while candidates continue it (free ends).
    3. **Fibre graph**: per line the per-slice centres are smoothed by a local
       quadratic fit over ``centreline_window_um`` of arc length, the radius is
       measured from the grey-value profile across the fibre (half-height
       between the fibre centre and the background level), and lines shorter
       than ``min_length_um`` are dropped.

    Parameters
    ----------
    volume : (Z, Y, X) array-like or :class:`ct2fibre.io.Volume`
        Grey values, fibres brighter than the background. Read one slab at a time.
    voxel_um : float, optional
        Voxel size in μm (default: ``volume.voxel_um``).
    params : TrackParams, optional
        XFiber parameters (defaults: the study's).
    slab : int, optional
        Core slices per slab (default: as many as fit ``memory_budget_mb``, at
        least two search-cone lengths).
    progress : callable, optional
        Called as ``progress(done_slices, total_slices)`` after each slab.

    Returns
    -------
    TrackResult

    Warns
    -----
    TrackWarning
        ``min_length_um`` exceeds the volume height; the fibres look much
        thinner or thicker than the template (wrong voxel size?); no candidate
        reached the seed threshold; the volume has no contrast.
    """
    params = params or TrackParams()
    if not isinstance(params, TrackParams):
        raise InputError(f"params must be a TrackParams, got {type(params).__name__}")
    vs, shape = _as_volume(volume, voxel_um)
    Z, Y, X = shape
    out_warn: list[str] = []
    t_start = time.perf_counter()
    eng = _Engine(params, vs)
    height_um = Z * vs
    if params.min_length_um > height_um:
        _warn(out_warn, f"min_length_um={params.min_length_um:g} μm exceeds the volume height "
              f"({height_um:.1f} μm = {Z} slices × {vs:g} μm): fibres running through the whole "
              f"stack are shorter than that and will be dropped; pass a smaller min_length_um")
    L = params.search_cone_length_um / vs
    h = int(math.ceil(L)) + 2  # trace halo (slices)
    s = eng.support
    bytes_per_slice = Y * X * 4 * 9  # data, smoothed, A, B, Q, C0 and temporaries
    if slab is None:
        slab = int(memory_budget_mb * 2**20 // bytes_per_slice) - 2 * (h + s)
        slab = max(slab, 2 * h, 16)
    slab = int(slab)
    if slab < 1:
        raise InputError(f"slab must be >= 1 slice, got {slab}")
    need_mb = (slab + 2 * (h + s)) * bytes_per_slice / 2**20
    try:
        import psutil

        avail_mb = psutil.virtual_memory().available / 2**20
    except Exception:  # pragma: no cover - psutil is a dependency
        avail_mb = float("inf")
    if need_mb > 0.8 * avail_mb:
        raise InputError(f"a slab of {slab} slices of {Y} × {X} voxels needs ~{need_mb:.0f} MB but only "
                         f"{avail_mb:.0f} MB are available; pass a smaller slab (--slab)")
    tr = dict(L=L, cos_a=math.cos(math.radians(params.search_cone_angle_deg)),
              alpha=math.radians(params.search_cone_angle_deg),
              min_step=params.min_step_pct / 100.0 * L, md=params.min_distance_um / vs,
              rc=params.outer_radius_um / vs, cdir=params.direction_coefficient,
              minq=params.min_continuation_quality, max_gap=max(1.0, params.max_gap_um / vs),
              ext_max=int(math.ceil(0.5 * params.cylinder_length_um / vs)) + 2)
    chunks: dict[int, list] = {}
    tips: dict[int, np.ndarray] = {}
    prev_used = np.zeros((0, 3))
    next_label = 0
    stats = dict(candidates=0, seeds=0, lines=0, short_dropped=0, best_correlation=0.0)
    times = dict(correlation_s=0.0, trace_s=0.0, graph_s=0.0)
    bg_fg = None
    radii_seen: list[np.ndarray] = []
    n_radii = 0
    cache = (np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 3)), np.zeros(0))
    cache_hi = 0
    constant = True
    for z0 in range(0, Z, slab):
        z1 = min(z0 + slab, Z)
        last = z1 >= Z
        c_lo, c_hi = max(0, z0 - h), min(Z, z1 + h)
        # candidates of slices [c_lo, new_lo) were found by the previous slab (its upper halo): reuse them
        new_lo = max(c_lo, cache_hi)
        d_lo, d_hi = max(0, new_lo - s), min(Z, c_hi + s)
        t0 = time.perf_counter()
        data = np.asarray(volume[d_lo:d_hi], dtype=np.float32)
        if data.shape != (d_hi - d_lo, Y, X):
            raise InputError(f"reading slices {d_lo}..{d_hi} gave shape {data.shape}, expected {(d_hi - d_lo, Y, X)}")
        if constant and float(data.max()) > float(data.min()):
            constant = False
        sm = eng.smooth(data)
        if bg_fg is None:
            bg_fg = _levels(sm)
        # correlate only inside the box holding the yarn (real scans: a small part of the field of view)
        by0, by1, bx0, bx1 = _content_box(sm, bg_fg, int(math.ceil(params.mask_radius_um / vs)) + 3)
        stats["box_share"] = max(stats.get("box_share", 0.0), (by1 - by0) * (bx1 - bx0) / float(Y * X))
        if (by1 - by0) * (bx1 - bx0) < 0.9 * Y * X:
            sm = np.ascontiguousarray(sm[:, by0:by1, bx0:bx1])
        else:
            by0, bx0 = 0, 0
        M = eng.maps(sm)  # also for the full hemisphere: the axial candidate filter needs them
        zn, yn, xn, cn, on = _candidates(eng, sm, M, new_lo - d_lo, c_hi - d_lo, 0.5 * (bg_fg[0] + bg_fg[1]), d_lo)
        # radius at every candidate now, while its grey values are at hand
        rn = _radius_vox(sm, np.column_stack([xn, yn, zn.astype(np.float64)]), on, eng, bg_fg)
        del M, sm, data
        zn = zn + d_lo
        yn = yn + by0
        xn = xn + bx0
        zc = np.concatenate([cache[0], zn])
        yc = np.concatenate([cache[1], yn])
        xc = np.concatenate([cache[2], xn])
        cc = np.concatenate([cache[3], cn])
        oc = np.concatenate([cache[4], on])
        rc_all = np.concatenate([cache[5], rn])
        cache_hi = c_hi
        times["correlation_s"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        order = np.lexsort((xc, zc))
        zc, yc, xc, cc, oc, rc_all = zc[order], yc[order], xc[order], cc[order], oc[order], rc_all[order]
        keep_next = zc >= z1 - h  # the next slab's lower halo
        cache = (zc[keep_next], yc[keep_next], xc[keep_next], cc[keep_next], oc[keep_next], rc_all[keep_next])
        zstart = np.searchsorted(zc, np.arange(c_lo, c_hi + 1)).astype(np.int64)
        n = len(zc)
        stats["candidates"] += int(np.count_nonzero((zc >= z0) & (zc < z1)))
        if n:
            stats["best_correlation"] = max(stats["best_correlation"], float(cc.max()))
        used = np.full(n, -1, np.int64)
        if len(prev_used) and n:
            tree = cKDTree(np.column_stack([xc, yc, zc * 100.0]))
            dd, ii = tree.query(np.column_stack([prev_used[:, 0], prev_used[:, 1], prev_used[:, 2] * 100.0]),
                                distance_upper_bound=0.5)
            used[ii[np.isfinite(dd)]] = -2
            logger.debug("matched %d of %d previously taken candidates", int(np.isfinite(dd).sum()), len(dd))
        core = (zc >= z0) & (zc < z1)
        seeds = np.flatnonzero(core & (cc >= params.min_seed_correlation))
        seeds = seeds[np.argsort(-cc[seeds], kind="stable")].astype(np.int64)
        stats["seeds"] += len(seeds)
        tip_labels = np.array(sorted(tips), np.int64)
        tip_arr = np.array([tips[k] for k in tip_labels], np.float64).reshape(-1, 6)
        path = np.empty(max(n, 1), np.int64)
        runs = np.empty((len(tip_labels) + len(seeds) + 1, 3), np.int64)
        nr, next_label = KT._trace_slab(
            zc.astype(np.int64), yc, xc, cc, oc[:, 0].copy(), oc[:, 1].copy(), oc[:, 2].copy(), zstart,
            int(c_lo), used, tip_arr, tip_labels, seeds, float(params.min_seed_correlation), int(next_label),
            tr["L"], tr["cos_a"], tr["alpha"], tr["min_step"], tr["md"], tr["rc"], tr["cdir"], tr["minq"],
            tr["max_gap"], tr["ext_max"], path, runs)
        times["trace_s"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        new_tips: dict[int, np.ndarray] = {}
        kept_all = []
        for label, a, b in runs[:nr]:
            idx = path[a:b]
            keep = idx if last else idx[zc[idx] < z1]
            if len(keep):
                pts = np.column_stack([xc[keep], yc[keep], zc[keep].astype(np.float64)])
                rad = rc_all[keep]
                chunks.setdefault(int(label), []).append((pts, cc[keep], rad))
                kept_all.append(pts)
                if n_radii < 200_000:  # a bounded sample for the data's median radius
                    radii_seen.append(rad[np.isfinite(rad)] * vs)
                    n_radii += len(radii_seen[-1])
            reaches_top = (not last) and len(idx) and bool(np.any(zc[idx] >= z1))
            if reaches_top:
                if len(keep):
                    tip_p = np.array([xc[keep[-1]], yc[keep[-1]], float(zc[keep[-1]])])
                    o = oc[keep[-1]].astype(np.float64)
                    if len(keep) >= 2:
                        step = tip_p - np.array([xc[keep[-2]], yc[keep[-2]], float(zc[keep[-2]])])
                    else:
                        step = np.array([0.0, 0.0, 1.0])
                    if o @ step < 0:
                        o = -o
                    new_tips[int(label)] = np.concatenate([tip_p, o])
                elif int(label) in tips:
                    new_tips[int(label)] = tips[int(label)]
        tips = new_tips
        stats["lines"] = next_label
        # candidates this slab took below the next slab's start are consumed there too
        taken = (used != -1) & (zc >= z1 - h) & (zc < z1)
        prev_used = np.column_stack([xc[taken], yc[taken], zc[taken].astype(np.float64)])
        times["graph_s"] += time.perf_counter() - t0
        if progress is not None:
            progress(z1, Z)
        logger.debug("slab %d-%d: %d candidates, %d seeds, %d open lines", z0, z1, n, len(seeds), len(tips))

    t0 = time.perf_counter()
    fibres: list[Fibre] = []
    for label in sorted(chunks):
        parts = chunks[label]
        pts = np.concatenate([p for p, _, _ in parts])
        corr = np.concatenate([c for _, c, _ in parts])
        rad = np.concatenate([r for _, _, r in parts])
        f = build_fibre(len(fibres) + 1, pts, corr, rad, vs, params)
        if f is None:
            stats["short_dropped"] += 1
            continue
        fibres.append(f)
    times["graph_s"] += time.perf_counter() - t0
    times["total_s"] = time.perf_counter() - t_start
    stats.update(times)
    radii = np.concatenate(radii_seen) if radii_seen else np.zeros(0)
    r_data = float(np.median(radii)) if len(radii) >= 20 else None
    if constant:
        _warn(out_warn, "the volume has a constant grey value: no fibres to track")
    else:
        how = "measured on the traced fibres"
        if r_data is None:
            mid = np.asarray(volume[Z // 2], dtype=np.float32)[None]
            r_data = suggest_fibre_radius_um(mid, vs)
            how = "a rough estimate from thresholding the middle slice"
        r_nom = 0.5 * (params.outer_radius_um + params.mask_radius_um)
        if r_data is not None and not (0.65 <= r_data / r_nom <= 1.5):
            _warn(out_warn, f"the fibres look {r_data:.2f} μm in radius ({how}) but the template expects "
                  f"{params.outer_radius_um:g}–{params.mask_radius_um:g} μm: check the voxel size "
                  f"({vs:g} μm; {vs * r_nom / r_data:.3g} μm would make them match) or set "
                  f"outer_radius_um/mask_radius_um to the fibres' radius")
        d_vox = 2 * r_nom / vs
        if d_vox < SMALL_FIBRE_VOX and params.min_seed_correlation > 70 and stats["seeds"] > 0:
            _warn(out_warn, f"the fibres are only ~{d_vox:.1f} voxels across (template radius "
                  f"{r_nom:g} μm at {vs:g} μm): their correlation is noisier and fibres touching "
                  f"others may not reach min_seed_correlation={params.min_seed_correlation:g}; "
                  f"min_seed_correlation=70 recovers them on the phantoms (benchmarks/bench_track.py part D)")
        if stats["seeds"] == 0:
            _warn(out_warn, f"no candidate reached min_seed_correlation={params.min_seed_correlation:g} "
                  f"(best correlation {stats['best_correlation']:.1f}): no lines traced; lower "
                  f"min_seed_correlation or check that fibres are brighter than the background")
    stats["radius_um_data"] = r_data
    logger.info("tracked %d fibres (%d lines, %d dropped as shorter than %g μm) in %.2f s",
                len(fibres), stats["lines"], stats["short_dropped"], params.min_length_um, times["total_s"])
    return TrackResult(fibres, params, vs, shape, stats, out_warn)


def _candidates(eng: _Engine, sm, M, lo: int, hi: int, level: float, z_offset: int = 0):
    """Candidate centres in slices lo..hi of the slab: (z, y, x, C 0–100, orientation (N, 3)).

    A fibre centre is brighter than ``level`` (half-way between background and
    fibre): darker peaks — the axial filter's fading tail past a fibre end
    (free ends, staple gaps) and the gaps between fibres, ~23 % of the peaks
    on the ring-spun phantom — are dropped before the orientation search.
    ``z_offset``: the slab's first slice in the volume (key slices of the
    orientation search are global, so tracks do not depend on the slab size).
    """
    p = eng.p
    Y, X = sm.shape[1:]
    if p.candidates == "dense":
        yy, xx = np.mgrid[:Y, :X]
        yy = yy.ravel().astype(np.float64)
        xx = xx.ravel().astype(np.float64)
        C = np.zeros(sm.shape, np.float32)
        for k in range(lo, hi):
            c, _, _, _ = eng.orient_at(sm, M, np.full(len(yy), k, np.int64), yy, xx, refine=False)
            C[k] = c.reshape(Y, X)
        z, y, x = eng.peaks(C, lo, hi, eng.cand_min)
    else:
        C0 = eng.axial_map(M)
        z, y, x = eng.peaks(C0, lo, hi, eng.cand_min)
    bright = _centre_grey(sm, z, y, x) >= level
    z, y, x = z[bright], y[bright], x[bright]
    if p.candidates == "dense" or eng.direct or p.orientation_search != "coarse-to-fine":
        c, dirs, y, x = eng.orient_at(sm, M, z, y, x, refine=True)
    else:
        c, dirs, y, x = _orient_with_prior(eng, sm, M, z, y, x, z_offset)
    y = np.clip(y, 0, Y - 1)
    x = np.clip(x, 0, X - 1)
    c = np.clip(c, 0, 1) * 100.0
    return np.asarray(z, np.int64), y, x, c, dirs


#: key slices of the orientation search (every third): the full search runs there, the slices
#: between start from the orientation of the same fibre in the adjacent key slice
_KEY = 3


def _orient_with_prior(eng: _Engine, sm, M, z, y, x, z_offset: int = 0):
    """Orientation search with the full set on every third slice, near a prior elsewhere.

    A fibre's orientation changes little from slice to slice: a candidate next
    to a key slice whose candidate, moved one slice along its orientation,
    lies within one voxel, searches only the orientations within 1.5 × the
    angular sampling of that one (and the full set when their best correlation
    is below the minimum continuation quality). Same tracks as the full search
    on the phantoms at ~60 % of its cost (benchmarks/bench_track.py).
    """
    n = len(z)
    key = ((z + z_offset) % _KEY) == 0
    c = np.empty(n)
    dirs = np.empty((n, 3))
    yo = np.empty(n)
    xo = np.empty(n)
    ki = np.flatnonzero(key)
    c[ki], dirs[ki], yo[ki], xo[ki], d_key = eng.orient_at(sm, M, z[ki], y[ki], x[ki], refine=True,
                                                           prior=np.full(len(ki), -1, np.int64))
    oi = np.flatnonzero(~key)
    prior = np.full(len(oi), -1, np.int64)
    if len(ki) and len(oi):
        tz = np.maximum(dirs[ki, 2], 1e-6)
        sx, sy = dirs[ki, 0] / tz, dirs[ki, 1] / tz
        # key candidates moved one slice up and one slice down along their orientation
        pts = np.concatenate([np.column_stack([xo[ki] + s * sx, yo[ki] + s * sy, (z[ki] + s) * 1e3])
                              for s in (1.0, -1.0)])
        src = np.concatenate([d_key, d_key])
        tree = cKDTree(pts)
        dist, j = tree.query(np.column_stack([x[oi], y[oi], z[oi] * 1e3]), distance_upper_bound=1.0)
        ok = np.isfinite(dist)
        prior[ok] = src[j[ok]]
    c[oi], dirs[oi], yo[oi], xo[oi], _ = eng.orient_at(sm, M, z[oi], y[oi], x[oi], refine=True, prior=prior,
                                                       prior_min=eng.cand_min)
    return c, dirs, yo, xo


def _centre_grey(sm: np.ndarray, z, y, x) -> np.ndarray:
    """Smoothed grey value at in-slice sub-voxel points (bilinear; slice ``z`` as given)."""
    if len(z) == 0:
        return np.zeros(0)
    return ndimage.map_coordinates(sm, np.vstack([np.asarray(z, np.float64), y, x]), order=1, mode="nearest")


def _content_box(sm: np.ndarray, bg_fg, margin: int):
    """(y0, y1, x0, x1) of the rows and columns holding fibres (above the mid grey level), plus margin.

    A row or column counts when at least half the slab's slices worth of its
    voxels are above the level (isolated noise voxels do not widen the box).
    """
    Z, Y, X = sm.shape
    bg, fg = bg_fg
    if not fg > bg:
        return 0, Y, 0, X
    above = sm > 0.5 * (bg + fg)
    need = max(2, Z // 2)
    rows = np.flatnonzero(above.sum(axis=(0, 2)) >= need)
    cols = np.flatnonzero(above.sum(axis=(0, 1)) >= need)
    if len(rows) == 0 or len(cols) == 0:
        return 0, Y, 0, X
    return (max(0, rows[0] - margin), min(Y, rows[-1] + 1 + margin),
            max(0, cols[0] - margin), min(X, cols[-1] + 1 + margin))


def _levels(sm: np.ndarray):
    """Background and fibre grey levels (means of the two Otsu classes of a sample)."""
    from skimage.filters import threshold_otsu

    v = sm[:: max(1, sm.shape[0] // 8)].ravel()
    if v.size > 2_000_000:
        v = v[:: v.size // 2_000_000]
    if float(v.max()) <= float(v.min()):
        return float(v.min()), float(v.min())
    t = threshold_otsu(v)
    lo, hi = v[v <= t], v[v > t]
    return float(lo.mean()), float(hi.mean() if hi.size else t)


def _radius_vox(sm, pts_local, orient, eng: _Engine, bg_fg, step=0.5):
    """Fibre radius (voxels) at each point from the in-slice profile across the fibre.

    The profile runs along the in-slice direction perpendicular to the tilt
    (where a tilted fibre's elliptical section has its true radius); the
    radius is the mean distance of the two half-height crossings between the
    centre value and the background level. NaN where no crossing is found.
    """
    n = len(pts_local)
    if n == 0:
        return np.zeros(0)
    rm = eng.p.mask_radius_um / eng.v
    T = 1.6 * rm
    t = np.arange(0, T + step / 2, step)
    ux, uy = -orient[:, 1].astype(np.float64), orient[:, 0].astype(np.float64)
    nn = np.hypot(ux, uy)
    flat = nn < 1e-3
    ux = np.where(flat, 1.0, ux / np.where(flat, 1.0, nn))
    uy = np.where(flat, 0.0, uy / np.where(flat, 1.0, nn))
    out = np.empty(n, np.float64)
    KG._half_height_radius(np.ascontiguousarray(sm, np.float32), np.ascontiguousarray(pts_local[:, 2]).astype(np.int64),
                           np.ascontiguousarray(pts_local[:, 1], np.float64),
                           np.ascontiguousarray(pts_local[:, 0], np.float64),
                           np.ascontiguousarray(ux), np.ascontiguousarray(uy), float(step), len(t),
                           float(bg_fg[0]), out)
    return out
