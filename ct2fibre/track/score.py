"""Accuracy of traced fibres against ground truth (recall, precision, RMS, completeness, ...).

Both sets are resampled at ``spacing_um`` (1 μm) along their polylines.
With ``r`` the truth fibre's radius:

* **recall** — share of truth length within ``r`` of some track;
* **precision** — share of track length within ``r`` of some truth fibre
  (``r`` of the nearest one);
* **rms_um** — RMS distance from matched truth samples to the nearest track
  polyline (point-to-segment distance, so the resampling adds no error),
  leaving out samples beyond a track's end (those count in recall/ends);
* **completeness** — mean over truth fibres of the share of the fibre
  covered by its single best track (the track nearest to most of its samples);
* **fragmentation** — mean over truth fibres of (number of tracks covering at
  least ``min_cover_um`` of it − 1), counted over covered fibres;
* **merges** — number of tracks covering at least ``min_cover_um`` of two or
  more truth fibres;
* **free ends** — truth ends farther than one diameter from every volume face
  (when ``bounds_um`` is given): share whose best track (the one covering most
  of that truth fibre) ends within two diameters of them, and the mean and
  median distance (a truth fibre no track covers counts as not found);
* **cut by a face** — truth fibres whose axis comes within their radius of an
  x or y face of the volume, on either side (``bounds_um``; part of the
  cross-section lies outside the scan): how many, and the recall over their
  samples within that radius of the face with the axis inside the volume
  (also included in ``recall``); ``outside_share``: share of the truth length
  whose axis lies outside the x-y faces (at most half the section visible:
  out of scope for the tracker, whose centres lie inside the volume; included
  in ``recall``); ``recall_inside``: recall over the truth samples whose axis
  lies inside the x-y faces.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from .._shared.errors import InputError
from .._shared.types import Fibre

__all__ = ["Score", "score_tracks", "resample_polyline"]


@dataclass(frozen=True)
class Score:
    """Accuracy figures of :func:`score_tracks` (lengths in μm)."""

    recall: float
    precision: float
    rms_um: float
    completeness: float
    fragmentation: float
    merges: int
    n_truth: int
    n_tracks: int
    free_ends: int
    free_ends_found: float
    free_end_error_um: float
    free_end_median_um: float = float("nan")
    n_face_cut: int = 0
    face_cut_recall: float = float("nan")
    outside_share: float = 0.0
    recall_inside: float = float("nan")

    def as_dict(self) -> dict:
        return asdict(self)

    def __str__(self) -> str:
        return (f"recall {self.recall:.3f}  precision {self.precision:.3f}  RMS {self.rms_um:.3f} μm  "
                f"completeness {self.completeness:.3f}  fragmentation {self.fragmentation:.2f}  "
                f"merges {self.merges}  tracks {self.n_tracks}/{self.n_truth}")


def resample_polyline(points, spacing: float) -> np.ndarray:
    """Points every ``spacing`` along a polyline (first and last point included)."""
    p = np.asarray(points, np.float64)
    if len(p) < 2:
        return p.copy()
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return p[:1].copy()
    n = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, p[:, k]) for k in range(3)])


def _samples(fibres, spacing):
    pts, lab, rad = [], [], []
    for i, f in enumerate(fibres):
        q = resample_polyline(f.points_um, spacing)
        pts.append(q)
        lab.append(np.full(len(q), i))
        r = f.radius_um
        if r is None:
            rad.append(np.full(len(q), np.nan))
        else:
            seg = np.linalg.norm(np.diff(f.points_um, axis=0), axis=1)
            s = np.concatenate([[0.0], np.cumsum(seg)])
            t = np.linspace(0, s[-1], len(q)) if len(q) > 1 else np.zeros(1)
            rad.append(np.interp(t, s, r) if len(s) > 1 else np.full(len(q), r[0]))
    if not pts:
        return np.zeros((0, 3)), np.zeros(0, int), np.zeros(0)
    return np.concatenate(pts), np.concatenate(lab), np.concatenate(rad)


def _dist_to_polylines(query, pts, lab, tree, k=4):
    """Distance from each query point to the nearest polyline segment (and its polyline)."""
    nq = len(query)
    if len(pts) == 0 or nq == 0:
        return np.full(nq, np.inf), np.full(nq, -1)
    k = min(k, len(pts))
    _, ii = tree.query(query, k=k)
    ii = ii.reshape(nq, k)
    best = np.full(nq, np.inf)
    best_lab = np.full(nq, -1)
    at_end = np.zeros(nq, bool)
    first = np.r_[True, lab[1:] != lab[:-1]]
    last = np.r_[lab[1:] != lab[:-1], True]
    for col in range(k):
        j = ii[:, col]
        for nb in (j - 1, j + 1):
            ok = (nb >= 0) & (nb < len(pts))
            nbc = np.clip(nb, 0, len(pts) - 1)
            ok &= lab[nbc] == lab[j]
            a = pts[j]
            b = np.where(ok[:, None], pts[nbc], a)
            ab = b - a
            den = np.einsum("ij,ij->i", ab, ab)
            with np.errstate(invalid="ignore", divide="ignore"):
                t = np.where(den > 0, np.einsum("ij,ij->i", query - a, ab) / den, 0.0)
            t = np.clip(t, 0, 1)
            d = np.linalg.norm(query - (a + t[:, None] * ab), axis=1)
            better = d < best
            best = np.where(better, d, best)
            best_lab = np.where(better, lab[j], best_lab)
            # nearest location is a polyline's end vertex (beyond its end): not a centreline error
            end_v = ((t <= 0) & first[j] & (nb == j - 1)) | ((t <= 0) & last[j] & (nb == j + 1)) | ~ok
            end_v &= (first[j] | last[j])
            at_end = np.where(better, end_v, at_end)
    return best, best_lab, at_end


def score_tracks(tracks: list[Fibre], truth: list[Fibre], *, spacing_um: float = 1.0,
                 default_radius_um: float = 5.0, bounds_um=None, min_cover_um: float = 20.0) -> Score:
    """Score ``tracks`` against ``truth`` (both lists of :class:`~ct2fibre.Fibre`, μm).

    Parameters
    ----------
    spacing_um : float
        Resampling step along both sets.
    default_radius_um : float
        Match radius where a truth fibre has no ``radius_um``.
    bounds_um : ((x0, x1), (y0, y1), (z0, z1)), optional
        Volume extent, to tell free fibre ends from ends cut by a face.
    min_cover_um : float
        Length of a truth fibre a track must cover to count in fragmentation
        and merges.
    """
    if spacing_um <= 0:
        raise InputError(f"spacing_um must be > 0, got {spacing_um}")
    tp, tl, tr = _samples(truth, spacing_um)
    if len(tp) == 0:
        raise InputError("truth holds no fibres: nothing to score against")
    tr = np.where(np.isfinite(tr), tr, default_radius_um)
    kp, kl, _ = _samples(tracks, spacing_um)
    n_truth, n_tracks = len(truth), len(tracks)
    if len(kp) == 0:
        return Score(0.0, 0.0, float("nan"), 0.0, 0.0, 0, n_truth, 0, 0, float("nan"), float("nan"))
    ktree = cKDTree(kp)
    ttree = cKDTree(tp)
    d_t, lab_t, end_t = _dist_to_polylines(tp, kp, kl, ktree)
    matched = d_t <= tr
    recall = float(matched.mean())
    inner = matched & ~end_t
    rms = float(np.sqrt(np.mean(d_t[inner] ** 2))) if inner.any() else float("nan")
    d_k, lab_k, _ = _dist_to_polylines(kp, tp, tl, ttree)
    r_k = tr[np.clip(ttree.query(kp)[1], 0, len(tp) - 1)]
    precision = float(np.mean(d_k <= r_k))
    # coverage matrix: samples of truth i nearest to track j (within radius)
    comp = []
    frag = []
    cover_min = max(1, int(round(min_cover_um / spacing_um)))
    pair_counts: dict[tuple[int, int], int] = {}
    for i in range(n_truth):
        sel = (tl == i) & matched
        n_i = int(np.count_nonzero(tl == i))
        if not sel.any():
            comp.append(0.0)
            continue
        ids, counts = np.unique(lab_t[sel], return_counts=True)
        comp.append(float(counts.max()) / n_i)
        frag.append(max(0, int(np.count_nonzero(counts >= cover_min)) - 1))
        for j, c in zip(ids, counts):
            pair_counts[(i, int(j))] = int(c)
    per_track: dict[int, int] = {}
    for (i, j), c in pair_counts.items():
        if c >= cover_min:
            per_track[j] = per_track.get(j, 0) + 1
    merges = int(sum(1 for v in per_track.values() if v >= 2))
    # free ends
    n_free, found, errs = 0, 0, []
    n_cut, cut_recall, outside, recall_in = 0, float("nan"), 0.0, float("nan")
    if bounds_um is not None:
        b = np.asarray(bounds_um, np.float64).reshape(3, 2)
        # fibres cut by an x or y face: axis within the fibre's radius of it
        face_d = np.minimum(np.minimum(tp[:, 0] - b[0, 0], b[0, 1] - tp[:, 0]),
                            np.minimum(tp[:, 1] - b[1, 0], b[1, 1] - tp[:, 1]))
        n_cut = int(len(np.unique(tl[np.abs(face_d) <= tr])))
        cut = (face_d >= 0) & (face_d <= tr)
        if cut.any():
            cut_recall = float(matched[cut].mean())
        outside = float(np.mean(face_d < 0))
        recall_in = float(matched[face_d >= 0].mean()) if np.any(face_d >= 0) else float("nan")
        ends_k = [(f.points_um[0], f.points_um[-1]) for f in tracks]
        for i, f in enumerate(truth):
            r = float(np.nanmean(f.radius_um)) if f.radius_um is not None else default_radius_um
            for e in (f.points_um[0], f.points_um[-1]):
                if np.all(e - b[:, 0] > 2 * r) and np.all(b[:, 1] - e > 2 * r):
                    n_free += 1
                    sel = (tl == i) & matched
                    if not sel.any():
                        continue
                    ids, counts = np.unique(lab_t[sel], return_counts=True)
                    j = int(ids[np.argmax(counts)])
                    d = min(np.linalg.norm(ends_k[j][0] - e), np.linalg.norm(ends_k[j][1] - e))
                    errs.append(d)
                    found += d <= 4 * r
    return Score(
        recall, precision, rms, float(np.mean(comp)), float(np.mean(frag)) if frag else 0.0, merges,
        n_truth, n_tracks, n_free, (found / n_free) if n_free else float("nan"),
        float(np.mean(errs)) if errs else float("nan"),
        float(np.median(errs)) if errs else float("nan"), n_cut, cut_recall, outside, recall_in,
    )
