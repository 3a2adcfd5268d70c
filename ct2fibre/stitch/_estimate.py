"""Overlap and x-y shift of one junction between two adjacent scan segments.

Two estimates, both reported:

- **SD estimate** (the study's algorithm, seed 000 section 2.2): the yarn
  centre of every slice of the two overlap windows; for each candidate
  overlap n (from ``min_overlap`` = 10 upwards) the standard deviation of
  the x-y differences of the centre points over the n overlapping slices;
  the overlap with minimal SD wins and the shift is the mean difference.
  It fails when the yarn centreline is nearly straight (flat SD curve).
- **Image estimate** (default result): slices band-passed (Gaussian 1 px
  minus Gaussian 3 px: no yarn envelope, less pixel noise); the normalised
  cross-correlation (NCC) of head slices with tail slices for every
  candidate overlap, at the current sub-pixel shift; the sub-pixel shift at
  the best overlap by upsampled cross-correlation
  (:func:`skimage.registration.phase_cross_correlation`,
  ``normalization=None``) of up to 16 slice pairs taken together as one 3-D
  correlation; iterated until overlap and shift settle, then the
  neighbouring overlaps (+-2) are re-scored each at its own best shift (a
  one-slice error can hide behind a sub-pixel shift where the yarn axis is
  inclined; the fibres' own motion cannot). NCC and correlation ignore
  brightness and contrast differences. Confidence (in [0, 1], see
  :func:`_image_confidence`): the peak-to-second-peak ratio of the NCC
  curve mapped to 0..1 (how much the winner dominates the best overlap
  >= 2 slices away, above the curve's median), times the significance of
  its margin over the slice-to-slice scatter of the NCC (erf of the
  margin in standard errors). Low texture along z (a flat NCC curve) or
  noise comparable with the margin gives a low confidence.

Conventions (DESIGN.md stitch report): ``overlap_slices`` leading slices of
segment k+1 repeat the last slices of segment k; ``shift_px = (dy, dx)``
added to segment k+1's pixel coordinates brings them into segment k's frame.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

from .._shared.errors import InputError

__all__ = ["Junction", "sd_curve", "estimate_junction"]

logger = logging.getLogger(__name__)

_METHODS = ("image", "sd")


@dataclass
class Junction:
    """Result for one pair of adjacent segments (k, k+1); see module docstring.

    ``overlap_slices`` and ``shift_px`` are the values used for stitching
    (the image estimate unless ``method="sd"``); the ``sd_*`` and
    ``image_*`` fields keep both estimates; confidences are in [0, 1].
    """

    overlap_slices: int
    shift_px: tuple[float, float]
    method: str
    sd_overlap_slices: int
    sd_shift_px: tuple[float, float]
    sd_curve_min: float
    sd_confidence: float
    image_overlap_slices: int | None = None
    image_shift_px: tuple[float, float] | None = None
    image_ncc: float | None = None
    image_confidence: float | None = None
    image_shift_spread_px: float | None = None
    agree: bool | None = None
    warnings: list[str] = field(default_factory=list)
    sd_curve: list[tuple[int, float]] = field(default_factory=list)
    ncc_curve: list[tuple[int, float]] = field(default_factory=list)

    @property
    def confidence(self) -> float:
        """Confidence of the estimate used."""
        if self.method == "image" and self.image_confidence is not None:
            return self.image_confidence
        return self.sd_confidence

    def to_dict(self) -> dict:
        """JSON-ready dict: the contract keys first, both estimates after."""
        d = asdict(self)
        out = {
            "overlap_slices": int(self.overlap_slices),
            "shift_px": [float(self.shift_px[0]), float(self.shift_px[1])],
            "method": self.method,
            "confidence": float(self.confidence),
            "sd_estimate": {
                "overlap_slices": int(self.sd_overlap_slices),
                "shift_px": [float(v) for v in self.sd_shift_px],
                "sd_px": float(self.sd_curve_min),
                "confidence": float(self.sd_confidence),
            },
            "sd_curve_min": float(self.sd_curve_min),
        }
        if self.image_overlap_slices is not None:
            out["image_estimate"] = {
                "overlap_slices": int(self.image_overlap_slices),
                "shift_px": [float(v) for v in self.image_shift_px],
                "ncc": float(self.image_ncc),
                "confidence": float(self.image_confidence),
                "shift_spread_px": float(self.image_shift_spread_px),
            }
            out["agree"] = bool(self.agree)
        out["warnings"] = list(d["warnings"])
        out["sd_curve"] = [[int(n), _json_float(s)] for n, s in self.sd_curve]
        out["ncc_curve"] = [[int(n), _json_float(s)] for n, s in self.ncc_curve]
        return out


def _json_float(v):
    v = float(v)
    return v if np.isfinite(v) else None


def sd_curve(tail_centres: np.ndarray, head_centres: np.ndarray, overlaps) -> tuple[np.ndarray, np.ndarray]:
    """SD of the centre differences and the mean shift for each candidate overlap.

    Parameters
    ----------
    tail_centres : (T, 2) ndarray of float
        (row, col) yarn centres of the last T slices of segment k (NaN = invalid).
    head_centres : (H, 2) ndarray of float
        Centres of the first H slices of segment k+1.
    overlaps : sequence of int
        Candidate overlaps n (each <= min(T, H)).

    Returns
    -------
    sd : (len(overlaps),) ndarray
        sqrt(var(dy) + var(dx)) over the n overlapping slices, px (NaN when
        fewer than half the slices have both centres).
    shift : (len(overlaps), 2) ndarray
        Mean (dy, dx) = tail - head over the overlap: the shift to add to
        segment k+1's coordinates.
    """
    T = len(tail_centres)
    sd = np.full(len(overlaps), np.nan)
    shift = np.full((len(overlaps), 2), np.nan)
    for t, n in enumerate(overlaps):
        d = tail_centres[T - n :] - head_centres[:n]
        ok = np.all(np.isfinite(d), axis=1)
        if ok.sum() < max(3, n // 2):
            continue
        d = d[ok]
        shift[t] = d.mean(axis=0)
        sd[t] = float(np.sqrt(d[:, 0].var() + d[:, 1].var()))
    return sd, shift


def _highpass(stack: np.ndarray, sigma: float, lo: float = 0.0) -> np.ndarray:
    """Band-pass each slice: Gaussian(lo) - Gaussian(sigma) (lo = 0: plain high-pass)."""
    out = np.empty(stack.shape, np.float32)
    for k in range(len(stack)):
        f = stack[k].astype(np.float32)
        g = cv2.GaussianBlur(f, (0, 0), lo) if lo > 0 else f
        out[k] = g - cv2.GaussianBlur(f, (0, 0), sigma)
    return out


def _crop_pair(shape, s):
    """Slices of T and H overlapping when T(y, x) ~ H(y - sy, x - sx), integer s."""
    ny, nx = shape
    sy, sx = int(s[0]), int(s[1])
    ty = slice(max(0, sy), min(ny, ny + sy))
    tx = slice(max(0, sx), min(nx, nx + sx))
    hy = slice(max(0, -sy), min(ny, ny - sy))
    hx = slice(max(0, -sx), min(nx, nx - sx))
    return (ty, tx), (hy, hx)


def _shift_frac(stack: np.ndarray, frac) -> np.ndarray:
    """Bilinear sub-pixel translation of every slice by ``frac = (dy, dx)``."""
    dy, dx = float(frac[0]), float(frac[1])
    if dy == 0 and dx == 0:
        return stack
    M = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
    ny, nx = stack.shape[1:]
    out = np.empty_like(stack)
    for k in range(len(stack)):
        out[k] = cv2.warpAffine(stack[k], M, (nx, ny), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return out


def _normalise_rows(a: np.ndarray) -> np.ndarray:
    a = a.reshape(len(a), -1).astype(np.float64)
    a -= a.mean(axis=1, keepdims=True)
    nrm = np.linalg.norm(a, axis=1, keepdims=True)
    nrm[nrm == 0] = 1.0
    return a / nrm


def _ncc_scores(T, H, shift, overlaps, hi_idx, sigma, lo, chunk=16):
    """Mean NCC of H[i] vs T[len(T) - n + i] for i in hi_idx, every n, at ``shift`` (dy, dx).

    H is moved by the sub-pixel part of the shift (bilinear) and both are
    cropped to their common area by the integer part: with only the rounded
    shift, the residual misregistration is partly absorbed by a z offset
    where the yarn axis is inclined, and the NCC peak moves by a slice.
    T is band-passed and correlated ``chunk`` slices at a time (memory stays
    at a few slices whatever the window length).
    """
    s = np.asarray(shift, dtype=np.float64)
    si = np.floor(s).astype(int)
    m = 2  # margin (px) against interpolation borders
    (ty, tx), (hy, hx) = _crop_pair(T.shape[1:], si)
    hb = _shift_frac(_highpass(H[hi_idx], sigma, lo), s - si)
    Hn = _normalise_rows(hb[:, hy, hx][:, m:-m, m:-m])
    nT = len(T)
    C = np.empty((len(hi_idx), nT))
    for a in range(0, nT, chunk):
        b = min(nT, a + chunk)
        Tn = _normalise_rows(_highpass(T[a:b], sigma, lo)[:, ty, tx][:, m:-m, m:-m])
        C[:, a:b] = Hn @ Tn.T
    scores = np.full(len(overlaps), np.nan)
    for t, n in enumerate(overlaps):
        j = nT - n + hi_idx
        ok = (j >= 0) & (j < nT) & (hi_idx < n)
        if ok.any():
            scores[t] = C[np.flatnonzero(ok), j[ok]].mean()
    return scores


def _pair_ncc_values(T, H, n, shift, idx, sigma, lo) -> np.ndarray:
    """NCC of H[i] vs T[len(T) - n + i] for each i in idx, with H moved by ``shift`` (sub-pixel)."""
    s = np.asarray(shift, dtype=np.float64)
    si = np.floor(s).astype(int)
    m = 2
    (ty, tx), (hy, hx) = _crop_pair(T.shape[1:], si)
    hb = _shift_frac(_highpass(H[idx], sigma, lo), s - si)[:, hy, hx][:, m:-m, m:-m]
    tb = _highpass(T[len(T) - n + idx], sigma, lo)[:, ty, tx][:, m:-m, m:-m]
    return np.sum(_normalise_rows(hb) * _normalise_rows(tb), axis=1)


def _paired_z(v_best: np.ndarray, v_other: np.ndarray) -> float:
    """Mean of the per-pair NCC differences in units of its standard error (inf if they never vary)."""
    d = np.asarray(v_best, dtype=np.float64) - np.asarray(v_other, dtype=np.float64)
    mean = float(d.mean())
    if mean <= 0:
        return 0.0
    se = float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else 0.0
    return mean / se if se > 0 else math.inf


def _image_confidence(ncc: np.ndarray, best: int, z_neighbours: float) -> float:
    """Confidence in [0, 1] of the image overlap: dominance x sharpness.

    ``ncc`` is the NCC curve over the candidate overlaps and ``best`` its
    winner; ``b`` is the curve's median (the no-match level) and ``c1`` the
    peak score.

    - dominance ``(c1 - c2) / (c1 - b)`` = ``1 - 1 / r``, the
      peak-to-second-peak ratio ``r = (c1 - b) / (c2 - b)`` mapped to 0..1:
      ``c2`` is the highest local maximum outside the peak's lobe (the run of
      overlaps around the winner reached going downhill, or staying above
      half maximum (c1 + b) / 2), or ``b`` if there is none;
      0 when another overlap matches as well (a repeating or flat pattern),
      1 when nothing outside the lobe rises above the baseline.
    - sharpness ``erf(z / sqrt 2)`` (= 2 P - 1, P the normal probability that
      the winner really beats the runner-up): ``z_neighbours`` is the
      smallest, over the other overlaps within +-2 slices each at its own
      best sub-pixel shift (a z error can hide behind a shift where the yarn
      axis is inclined), of the mean per-slice NCC difference (the same head
      slices matched at both) in units of its standard error. Low texture
      along z -- slices that barely change from one to the next -- or noise
      comparable with the margin gives z ~ 1 or less and a low confidence;
      no other candidate (``min_overlap == max_overlap``) gives 0. The
      standard error treats the head slices as independent; neighbouring
      slices are alike, so z is optimistic and the confidence a ranking
      rather than a calibrated probability (bench_imaging --part stitch:
      0.82-1.00 on the exact junctions; tests: ~0.7 where the fibres barely
      move between slices or the noise is tripled, 0 for fibres parallel to z).
    """
    v = np.asarray(ncc, dtype=np.float64)
    ok = np.isfinite(v)
    c1, base = v[best], float(np.median(v[ok]))
    if not c1 > base:
        return 0.0
    half = 0.5 * (c1 + base)
    # the peak's lobe: downhill from the winner, and anything above half maximum joined to it
    lo = best
    while lo > 0 and ok[lo - 1] and (v[lo - 1] <= v[lo] or v[lo - 1] >= half):
        lo -= 1
    hi = best
    while hi < len(v) - 1 and ok[hi + 1] and (v[hi + 1] <= v[hi] or v[hi + 1] >= half):
        hi += 1
    w = np.where(ok, v, -np.inf)
    left = np.r_[-np.inf, w[:-1]]
    right = np.r_[w[1:], -np.inf]
    peaks = ok & (w >= left) & (w >= right)
    peaks[lo : hi + 1] = False
    c2 = max(float(v[peaks].max()), base) if peaks.any() else base
    dominance = float(np.clip((c1 - c2) / (c1 - base), 0.0, 1.0))
    return dominance * float(math.erf(z_neighbours / math.sqrt(2.0)))


def _subpixel_shift(Tt, Hh, n, n_pairs, sigma, lo, upsample):
    """Sub-pixel (dy, dx) of head onto tail at overlap n and the pairs used.

    Both stacks are band-passed (Gaussian ``lo`` minus Gaussian ``sigma``):
    the low-pass removes the pixel-scale content where an interpolated
    (drift-corrected) segment differs most from the original, measured to
    cut the shift error on phantom segments from ~0.07 px to < 0.01 px.
    """
    pairs = np.unique(np.linspace(0, n - 1, min(n_pairs, n)).round().astype(int))
    A = _highpass(Tt[len(Tt) - n + pairs], sigma, lo)
    B = _highpass(Hh[pairs], sigma, lo)
    # one 3-D cross-correlation of the paired stacks: its dz = 0 plane is
    # the sum of the pairs' 2-D correlations. Plain (not phase-normalised)
    # correlation: measured 5-10x more accurate on noisy slices.
    if len(pairs) > 1:
        s3 = _phase_shift(A, B, upsample, normalization=None)
    else:
        s3 = np.r_[0.0, _phase_shift(A[0], B[0], upsample, None)]
    return s3, A, B


def _phase_shift(ref: np.ndarray, mov: np.ndarray, upsample: int, normalization="phase") -> np.ndarray:
    from skimage.registration import phase_cross_correlation

    shift, _, _ = phase_cross_correlation(ref, mov, upsample_factor=upsample, normalization=normalization)
    return np.asarray(shift, dtype=np.float64)


def _sd_confidence(sd: np.ndarray, best: int) -> float:
    """SD estimate's confidence: 1 - (SD at the winner) / (lowest SD >= 2 overlaps away), in [0, 1]."""
    v = np.asarray(sd, dtype=np.float64)
    far = np.abs(np.arange(len(v)) - best) >= 2
    rest = v[far & np.isfinite(v)]
    if rest.size == 0:
        return 0.0
    s1, s2 = v[best], rest.min()
    return float(np.clip(1.0 - s1 / s2, 0.0, 1.0)) if s2 > 0 else 0.0


def estimate_junction(
    tail: np.ndarray,
    head: np.ndarray,
    *,
    tail_centres: np.ndarray,
    head_centres: np.ndarray,
    min_overlap: int = 10,
    max_overlap: int | None = None,
    method: str = "image",
    max_sd_px: float = 1.0,
    min_ncc: float = 0.3,
    min_confidence: float = 0.05,
    highpass_px: float = 3.0,
    lowpass_px: float = 1.0,
    upsample: int = 100,
    n_pairs: int = 16,
    disagree_px: float = 1.0,
    crop_px: int | None = 512,
) -> Junction:
    """Estimate overlap and shift between the end of segment k and the start of k+1.

    Parameters
    ----------
    tail : (T, Y, X) ndarray
        The last T slices of segment k (grey; only used by the image method).
    head : (H, Y, X) ndarray
        The first H slices of segment k+1.
    tail_centres, head_centres : (T, 2), (H, 2) ndarray of float
        Yarn centres (row, col) px of those slices (NaN = invalid slice).
    min_overlap, max_overlap : int
        Candidate overlaps (slices); max defaults to min(T, H).
    method : {"image", "sd"}
        Which estimate is used; both are computed when "image".
    max_sd_px : float
        For ``method="sd"``: an SD minimum above this (px) means no plausible overlap.
    min_ncc, min_confidence : float
        For ``method="image"``: the NCC peak and its confidence must reach these.
    highpass_px : float
        Sigma (px) of the Gaussian subtracted before the NCC (removes the yarn
        envelope so that fibre structure decides).
    lowpass_px : float
        Sigma (px) of the Gaussian smoothing of both images for the overlap
        (NCC) scan and the sub-pixel shift: suppresses pixel noise and
        interpolation differences.
    upsample : int
        Sub-pixel factor of the phase correlation (100 = 0.01 px).
    n_pairs : int
        Slice pairs used for the NCC scan and the sub-pixel shift.
    disagree_px : float
        Shift difference (px) above which the estimates are said to disagree.
    crop_px : int or None
        The image estimate uses a ``crop_px`` square around the mean yarn
        centre of both windows (the yarn and its neighbourhood; a study scan's
        yarn is ~280 px across), not whole slices: memory and time scale with
        its area. It should hold the whole yarn (content cut by the crop
        edge biases the sub-pixel shift). None: whole slices.

    Returns
    -------
    Junction

    Raises
    ------
    InputError
        No plausible overlap: the message gives the SD curve's minimum (and the NCC peak).
    """
    if method not in _METHODS:
        raise InputError(f"stitch method must be one of {_METHODS}, got {method!r}")
    T, H = len(tail_centres), len(head_centres)
    lim = min(T, H)
    mx = lim if max_overlap is None else min(int(max_overlap), lim)
    mn = int(min_overlap)
    if mn < 2:
        raise InputError(f"min_overlap must be >= 2 slices, got {min_overlap}")
    if mx < mn:
        raise InputError(
            f"segments too short for the overlap search: need >= {mn} slices each, have {T} and {H}"
        )
    overlaps = np.arange(mn, mx + 1)
    sd, sh = sd_curve(np.asarray(tail_centres, float), np.asarray(head_centres, float), overlaps)
    if not np.isfinite(sd).any():
        raise InputError(
            "no plausible overlap: the yarn centre could not be measured in the overlap windows "
            "(empty slices?); check the threshold"
        )
    b = int(np.nanargmin(sd))
    n_sd = int(overlaps[b])
    s_sd = (float(sh[b, 0]), float(sh[b, 1]))
    sd_min = float(sd[b])
    sd_conf = _sd_confidence(np.where(np.isfinite(sd), sd, np.inf), b)
    j = Junction(
        overlap_slices=n_sd,
        shift_px=s_sd,
        method=method,
        sd_overlap_slices=n_sd,
        sd_shift_px=s_sd,
        sd_curve_min=sd_min,
        sd_confidence=sd_conf,
        sd_curve=list(zip(overlaps.tolist(), sd.tolist())),
    )
    if method == "sd":
        if not sd_min <= max_sd_px:
            raise InputError(
                f"no plausible overlap found: the SD curve's minimum is {sd_min:.3g} px at {n_sd} slices "
                f"(> max_sd_px={max_sd_px}); overlaps {mn}..{mx} were tried"
            )
        return j
    # --- image estimate ---
    if tail.shape[1:] != head.shape[1:]:
        raise InputError(f"segment slices differ in size: {tail.shape[1:]} vs {head.shape[1:]}")
    Tt = tail[len(tail) - mx :]
    Hh = head[:mx]
    if crop_px is not None:
        # the same square around the yarn in both segments: the shift of the
        # content is unchanged, the cost drops with the slice area
        side = int(crop_px)
        if side < 16:
            raise InputError(f"crop_px must be >= 16 px (or None for whole slices), got {crop_px}")
        ny, nx = Tt.shape[1:]
        cen = np.nanmean(np.vstack([tail_centres, head_centres]), axis=0)
        win = []
        for c, n in zip(cen, (ny, nx)):
            lo = int(np.clip(round(c - side / 2), 0, max(0, n - side))) if np.isfinite(c) else max(0, (n - side) // 2)
            win.append(slice(lo, min(n, lo + side)))
        Tt = Tt[:, win[0], win[1]]
        Hh = Hh[:, win[0], win[1]]

    def hp(img):
        return _highpass(img[None], highpass_px)[0]

    # coarse integer shift: phase correlation of the first head slice with the
    # tail slice the SD estimate pairs it with (neighbouring slices look alike,
    # so this is close even when the SD overlap is off)
    s_img = _phase_shift(hp(Tt[mx - n_sd]), hp(Hh[0]), 10)
    hi_idx = np.unique(np.linspace(0, mn - 1, min(n_pairs, mn)).round().astype(int))
    n_prev = None
    for _ in range(4):
        ncc = _ncc_scores(Tt, Hh, s_img, overlaps, hi_idx, highpass_px, lowpass_px)
        bi = int(np.nanargmax(ncc))
        n_img = int(overlaps[bi])
        s3, A, B = _subpixel_shift(Tt, Hh, n_img, n_pairs, highpass_px, lowpass_px, upsample)
        moved = float(np.max(np.abs(s3[1:] - s_img)))
        s_img = s3[1:]
        if n_img == n_prev and moved < 0.05:
            break
        n_prev = n_img
    # Joint check of the neighbouring overlaps, each at its own best shift:
    # where the yarn axis is inclined, a one-slice error can be partly
    # compensated by a sub-pixel shift, but the fibres' own motion cannot.
    # The same per-slice scores give the confidence's sharpness: how clearly
    # the winner beats the other candidates, each at its own best shift.
    cand = [int(n) for n in range(n_img - 2, n_img + 3) if mn <= n <= mx]
    z_nb = 0.0
    if len(cand) > 1:
        idx = np.unique(np.linspace(0, min(cand) - 1, min(2 * n_pairs, min(cand))).round().astype(int))
        best = (-np.inf, n_img, s3, A, B)
        vals = {}
        for n in cand:
            s3n, An, Bn = (s3, A, B) if n == n_img else _subpixel_shift(Tt, Hh, n, n_pairs, highpass_px, lowpass_px, upsample)
            vals[n] = _pair_ncc_values(Tt, Hh, n, s3n[1:], idx, highpass_px, lowpass_px)
            sc = float(np.mean(vals[n]))
            if sc > best[0]:
                best = (sc, n, s3n, An, Bn)
        _, n_img, s3, A, B = best
        s_img = s3[1:]
        bi = int(np.flatnonzero(overlaps == n_img)[0])
        z_nb = min(_paired_z(vals[n_img], vals[n]) for n in cand if n != n_img)
    pairs = np.arange(len(A))
    # spread of the single-pair estimates (coarser, 0.1 px) as a consistency check
    shifts = np.array([_phase_shift(A[i], B[i], 10, None) for i in range(len(pairs))])
    spread = float(np.max(np.linalg.norm(shifts - s_img, axis=1)))
    if abs(s3[0]) > 0.5:
        j.warnings.append(f"image match is off by {s3[0]:.2f} slices along z at the chosen overlap")
    peak = float(ncc[bi])
    conf = _image_confidence(ncc, bi, z_nb)
    j.image_overlap_slices = n_img
    j.image_shift_px = (float(s_img[0]), float(s_img[1]))
    j.image_ncc = peak
    j.image_confidence = conf
    j.image_shift_spread_px = spread
    j.ncc_curve = list(zip(overlaps.tolist(), ncc.tolist()))
    if peak < min_ncc or conf < min_confidence:
        raise InputError(
            f"no plausible overlap found: best image match NCC {peak:.3f} at {n_img} slices "
            f"(confidence {conf:.3f}; need NCC >= {min_ncc}, confidence >= {min_confidence}); "
            f"the SD curve's minimum is {sd_min:.3g} px at {n_sd} slices; overlaps {mn}..{mx} were tried"
        )
    dshift = float(np.hypot(s_img[0] - s_sd[0], s_img[1] - s_sd[1]))
    j.agree = (n_img == n_sd) and dshift <= disagree_px
    if not j.agree:
        msg = (
            f"SD and image estimates disagree: overlap {n_sd} vs {n_img} slices, "
            f"shift ({s_sd[0]:.2f}, {s_sd[1]:.2f}) vs ({s_img[0]:.2f}, {s_img[1]:.2f}) px; "
            f"using the image estimate (SD confidence {sd_conf:.2f}, image {conf:.2f})"
        )
        j.warnings.append(msg)
        logger.warning(msg)
    j.overlap_slices = n_img
    j.shift_px = j.image_shift_px
    return j
