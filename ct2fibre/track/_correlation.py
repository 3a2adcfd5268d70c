"""Cylinder correlation: template, orientation set, per-slice filter maps, candidates.

The template (XFiber's *Cylinder Correlation*) is a cylinder of length
``cylinder_length_um`` whose cross-section profile is ``t(ρ) = 0`` for
``ρ < inner``, 1 for ``inner ≤ ρ ≤ outer`` and falls linearly to 0 at the
mask radius; the correlation is Pearson's coefficient between ``t`` and the
(smoothed) grey values over the mask cylinder ``ρ ≤ mask``, ×100, clipped at 0
(formula in :mod:`._kernels_corr`), each voxel weighted by 1/ρ so that every
radius of the cross-section profile counts alike (a neighbour touching the
rim, common in a dense yarn, then lowers the score less than with uniform
weights: on the ring-spun phantom 96 % instead of 88 % of fibre centres reach
80). With the study's radii (outer 4, mask 5.5 μm)
a solid fibre of radius 4.5–6 μm scores > 90 without noise.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np

from .._shared.errors import InputError
from .._shared.validation import check_positive, check_volume
from . import _kernels_corr as K
from ._params import TrackParams

__all__ = ["cylinder_correlation", "Orientations", "orientation_set"]

logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------- orientations
@dataclass(frozen=True)
class Orientations:
    """A set of template orientations and the search plan over them.

    ``dirs`` (D, 3) unit vectors (x, y, z) with z >= 0; ``coarse`` indices
    evaluated first; ``nb_start``/``nb_idx`` a CSR list of fine orientations
    refined around each coarse one (``nb_start`` of length 1: exhaustive).
    """

    dirs: np.ndarray
    coarse: np.ndarray
    nb_start: np.ndarray
    nb_idx: np.ndarray
    n_fine: int


def _rings(cone_deg: float, step_deg: float) -> np.ndarray:
    cone = math.radians(cone_deg)
    step = math.radians(step_deg)
    out = [(0.0, 0.0, 1.0)]
    k = 1
    while True:
        th = k * step
        if th > cone + 1e-9:
            break
        full = 2 * math.pi if th < math.pi / 2 - 1e-9 else math.pi  # at 90° d and -d coincide
        n = max(1, int(round(full * math.sin(th) / step)))
        off = 0.5 * (k % 2)
        for j in range(n):
            ph = (j + off) * full / n
            out.append((math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)))
        k += 1
    return np.array(out, dtype=np.float64)


def orientation_set(cone_deg: float, sampling_deg: float, *, search: str = "exhaustive") -> Orientations:
    """Orientations within ``cone_deg`` of the z axis, ``sampling_deg`` apart (rings of equal tilt)."""
    fine = _rings(cone_deg, sampling_deg)
    if search == "exhaustive":
        return Orientations(fine, np.arange(len(fine), dtype=np.int64), np.zeros(1, np.int64),
                            np.zeros(0, np.int64), len(fine))
    coarse = _rings(cone_deg, 2 * sampling_deg)
    cosr = math.cos(math.radians(1.5 * sampling_deg))
    dots = np.abs(coarse @ fine.T)
    starts = [0]
    idx: list[int] = []
    for a in range(len(coarse)):
        nb = np.flatnonzero(dots[a] >= cosr)
        idx.extend(nb.tolist())
        starts.append(len(idx))
    dirs = np.vstack([fine, coarse])
    return Orientations(
        dirs,
        np.arange(len(fine), len(fine) + len(coarse), dtype=np.int64),
        np.array(starts, np.int64),
        np.array(idx, np.int64),
        len(fine),
    )


# --------------------------------------------------------------------------- templates
def _profile_sharp(rho, ri: float, ro: float, rm: float):
    t = np.where(rho < ri, 0.0, 1.0)
    ramp = (rm - rho) / (rm - ro)
    return np.where(rho > ro, np.clip(ramp, 0.0, 1.0), t)


def _profile(rho: np.ndarray, ri: float, ro: float, rm: float, blur: float = 0.0) -> np.ndarray:
    """Template cross-section t(ρ) (voxels): 0 inside ri, 1 to ro, linear to 0 at rm; blurred.

    ``blur`` is the σ (voxels) of an in-plane Gaussian applied to the sharp
    profile (the data's smoothing and a nominal half-voxel scanner blur), by
    the Hankel form of the 2-D convolution of a radial function:
    t_b(r) = ∫ t(ρ) ρ/σ² I0(rρ/σ²) exp(−(r² + ρ²)/2σ²) dρ.
    """
    if blur <= 0:
        return _profile_sharp(rho, ri, ro, rm)
    from scipy.special import i0e

    # integrand step h, output table every 0.02 voxel (linear interpolation of the smooth
    # blurred profile: error < 1e-4); a finer table cost ~0.15 s per call
    h = min(0.01, blur / 8)
    rr = np.arange(0.0, rm + 6 * blur + h, h)
    r_tab = np.arange(0.0, float(np.max(rho)) + 0.04, 0.02)
    f = _profile_sharp(rr, ri, ro, rm)
    s2 = blur * blur
    ker = (rr[None, :] / s2) * i0e(r_tab[:, None] * rr[None, :] / s2) * np.exp(
        -((r_tab[:, None] - rr[None, :]) ** 2) / (2 * s2))
    tab = (ker * f[None, :]).sum(axis=1) * h
    return np.interp(rho, r_tab, tab)


def template_blur(params: TrackParams, voxel_um: float) -> float:
    """σ (voxels) the template is blurred with: the smoothing and a nominal 0.5-voxel scanner blur."""
    return math.hypot(params.smoothing_um / voxel_um, PSF_VOX)


#: nominal scanner blur (Gaussian σ, voxels) built into the template
PSF_VOX = 0.5


def _radial_weight(rho: np.ndarray, rm: float) -> np.ndarray:
    """Weight 1/ρ (floored at 0.15·rm): every radius of the cross-section profile counts alike."""
    return rm / np.maximum(rho, 0.15 * rm)


def disc_kernels(params: TrackParams, voxel_um: float, *, supersample: int = 8):
    """2-D template and mask kernels (anti-aliased) and their constants.

    Returns ``(k_t, k_m, n1, st1, st21)``: ``k_t = m·t`` and ``k_m = m`` as
    (2R+1, 2R+1) float32, and per-slice ``Σm``, ``Σmt``, ``Σmt²/m``.
    """
    ri = params.inner_radius_um / voxel_um
    ro = params.outer_radius_um / voxel_um
    rm = params.mask_radius_um / voxel_um
    R = int(math.ceil(rm))
    s = supersample
    sub = (np.arange(s) + 0.5) / s - 0.5
    ax = np.arange(-R, R + 1, dtype=np.float64)
    yy = (ax[:, None, None, None] + sub[None, None, :, None])
    xx = (ax[None, :, None, None] + sub[None, None, None, :])
    rho = np.sqrt(yy**2 + xx**2)
    m = (rho <= rm) * _radial_weight(rho, rm)
    t = _profile(rho, ri, ro, rm, template_blur(params, voxel_um))
    km = m.mean(axis=(2, 3))
    kt = (m * t).mean(axis=(2, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        st2 = np.where(km > 0, kt**2 / np.where(km > 0, km, 1.0), 0.0)
    return kt.astype(np.float32), km.astype(np.float32), float(km.sum()), float(kt.sum()), float(st2.sum())


def interpolated_st2(kt: np.ndarray, km: np.ndarray, steps: int = 8) -> np.ndarray:
    """Σ(m·t)²/m of the bilinearly interpolated template at in-slice fractions (a, b)/steps.

    Reading the disc-filter maps at a fractional position (fy, fx) by bilinear
    interpolation correlates the image with the mixture of the template shifted
    to the four neighbouring voxels (weights (1−fy)(1−fx), ...): its Σm and Σmt
    equal the template's, its Σ(mt)²/m is lower. Returns the (steps+1, steps+1)
    table of that sum (float64), used by the correlation's denominator.
    """
    n = kt.shape[0]
    out = np.empty((steps + 1, steps + 1))
    kt64 = kt.astype(np.float64)
    km64 = km.astype(np.float64)
    for a in range(steps + 1):
        for b in range(steps + 1):
            fy, fx = a / steps, b / steps
            mt = np.zeros((n + 1, n + 1))
            mm = np.zeros((n + 1, n + 1))
            for dy, dx, w in ((0, 0, (1 - fy) * (1 - fx)), (0, 1, (1 - fy) * fx), (1, 0, fy * (1 - fx)),
                              (1, 1, fy * fx)):
                mt[dy:dy + n, dx:dx + n] += w * kt64
                mm[dy:dy + n, dx:dx + n] += w * km64
            ok = mm > 0
            out[a, b] = float(np.sum(mt[ok] ** 2 / mm[ok]))
    return out


def direct_template(params: TrackParams, voxel_um: float, dirs: np.ndarray):
    """Sample offsets (D, S, 3) as (dz, dy, dx), template values (S,) and weights (S,) of the 3-D template."""
    ri = params.inner_radius_um / voxel_um
    ro = params.outer_radius_um / voxel_um
    rm = params.mask_radius_um / voxel_um
    half = 0.5 * params.cylinder_length_um / voxel_um
    R = int(math.ceil(rm))
    H = int(math.floor(half))
    g = np.arange(-R, R + 1, dtype=np.float64)
    w = np.arange(-H, H + 1, dtype=np.float64)
    U, V, W = np.meshgrid(g, g, w, indexing="ij")
    rho = np.sqrt(U**2 + V**2)
    keep = rho <= rm
    U, V, W, rho = U[keep], V[keep], W[keep], rho[keep]
    tw = _profile(rho, ri, ro, rm, template_blur(params, voxel_um))
    ww = _radial_weight(rho, rm)
    offs = np.empty((len(dirs), len(U), 3), np.float32)
    for k, d in enumerate(dirs):
        e1, e2 = _frame(d)
        p = U[:, None] * e1 + V[:, None] * e2 + W[:, None] * d  # (S, 3) as x, y, z
        offs[k, :, 0] = p[:, 2]
        offs[k, :, 1] = p[:, 1]
        offs[k, :, 2] = p[:, 0]
    return offs, tw.astype(np.float64), ww.astype(np.float64)


def _frame(d: np.ndarray):
    a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(d, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return e1, e2


# --------------------------------------------------------------------------- engine
class _Engine:
    """Per-volume constants (kernels, orientations) shared by all slabs."""

    def __init__(self, params: TrackParams, voxel_um: float):
        self.p = params
        self.v = voxel_um
        self.orient = orientation_set(params.orientation_cone_deg, params.angular_sampling_deg,
                                      search=params.orientation_search)
        self.direct = params.orientation_cone_deg > 45.0
        d = self.orient.dirs
        self.kt, self.km, self.n1, self.st1, self.st21 = disc_kernels(params, voxel_um)
        self.t2_table = interpolated_st2(self.kt, self.km)
        # orientations of the fine set near each orientation (a prior from the neighbouring slice)
        fine = d[: self.orient.n_fine]
        near = np.abs(d @ fine.T) >= math.cos(math.radians(1.5 * params.angular_sampling_deg))
        self.pnb_start = np.concatenate([[0], np.cumsum(near.sum(axis=1))]).astype(np.int64)
        self.pnb_idx = np.nonzero(near)[1].astype(np.int64)
        half = 0.5 * params.cylinder_length_um / voxel_um
        if self.direct:
            self.offs, self.tw, self.ww = direct_template(params, voxel_um, d)
            self.half_slices = int(math.ceil(half)) + 1
        else:
            dz = np.maximum(d[:, 2], 1e-6)
            self.tx = d[:, 0] / dz
            self.ty = d[:, 1] / dz
            self.kk = np.maximum(1, np.round(half * d[:, 2])).astype(np.int64)
            self.half_slices = int(self.kk.max())
            #: slice stride of the sheared sums (about 7 slices per template: same accuracy as every
            #: second slice on the phantoms, 20 % less CPU; see benchmarks/bench_track.py)
            self.kstep = max(1, int(round(half / 3.0)))
            self.dstep = 0.5 * math.tan(math.radians(params.angular_sampling_deg))
        self.sigma = params.smoothing_um / voxel_um
        self.smooth_halo = int(math.ceil(3 * self.sigma)) if self.sigma > 0 else 0
        # short axis-aligned cylinder for candidate centres
        self.w0 = max(1, int(round(params.outer_radius_um / voxel_um)))
        self.w0 += (self.w0 + 1) % 2  # odd
        self.peak_radius = max(1, int(round(0.8 * params.outer_radius_um / voxel_um)))
        self.cand_min = params.min_continuation_quality / 100.0
        #: slices of grey values needed on each side of a slice to correlate it
        self.support = self.smooth_halo + max(self.half_slices, self.w0 // 2) + 1
        #: kernel spectra for :meth:`maps`, per padded slice size
        self._spec_key = None
        self._spec = None
        self._face_key = None
        self._face = None
        self._buffers: dict[str, np.ndarray] = {}

    # -- per-slab preparation -------------------------------------------------
    def _buffer(self, name: str, shape) -> np.ndarray:
        """A float32 work array of ``shape`` reusing this engine's memory for ``name``.

        Slabs of a stream need arrays of similar size one after the other;
        reusing them saves the page faults of fresh ~100 MB allocations per
        slab. The previous content is lost.
        """
        n = int(np.prod(shape))
        buf = self._buffers.get(name)
        if buf is None or buf.size < n:
            buf = np.empty(n, np.float32)
            self._buffers[name] = buf
        return buf[:n].reshape(shape)

    def smooth(self, data: np.ndarray) -> np.ndarray:
        """Gaussian smoothing (σ = ``smoothing_um``, truncated at 3σ, edges replicated), float32.

        Same kernel as ``scipy.ndimage.gaussian_filter(mode="nearest", truncate=3)``
        (agrees to ~1e-7 of the grey range) as separable OpenCV passes: in-slice
        per slice, then along z on the (Z, Y·X) view; ~2.5× less CPU.
        """
        v = np.ascontiguousarray(data, dtype=np.float32)
        if self.sigma <= 0:
            return v
        r = int(3.0 * self.sigma + 0.5)
        t = np.arange(-r, r + 1, dtype=np.float64)
        g = np.exp(-0.5 * t * t / (self.sigma * self.sigma))
        g = (g / g.sum()).astype(np.float32)
        Z, Y, X = v.shape
        out = self._buffer("smooth", v.shape)
        for k in range(Z):
            cv2.sepFilter2D(v[k], cv2.CV_32F, g, g, dst=out[k], borderType=cv2.BORDER_REPLICATE)
        flat = out.reshape(Z, Y * X)
        flat[...] = cv2.sepFilter2D(flat, cv2.CV_32F, np.ones(1, np.float32), g, borderType=cv2.BORDER_REPLICATE)
        return out

    def maps(self, sm: np.ndarray) -> np.ndarray:
        """Per-slice disc-filter maps (3, Z, Y, X): I⋆(m·t), I⋆m, I²⋆m.

        Correlation by FFT per slice (OpenCV, real packed spectra): two forward
        and three inverse transforms per slice, the kernel spectra computed
        once; the slices are zero-padded, and :meth:`face_constants` gives the
        template sums of the disc clipped to the slice, so that near an x-y
        face the correlation is that of the template clipped to the volume and
        renormalised (fibres cut by a face). (Slices in two threads measured
        slower on the loaded 2-core machine: not done.)
        """
        Z, Y, X = sm.shape
        R = self.kt.shape[0] // 2
        H = cv2.getOptimalDFTSize(Y + 2 * R)
        W = cv2.getOptimalDFTSize(X + 2 * R)
        key = (H, W)
        if self._spec_key != key:
            specs = []
            for k in (self.kt, self.km):
                buf = np.zeros((H, W), np.float32)
                buf[: k.shape[0], : k.shape[1]] = k
                specs.append(cv2.dft(buf, flags=0))
            self._spec, self._spec_key = specs, key
        kt_f, km_f = self._spec
        M = self._buffer("maps", (3, Z, Y, X))
        b1 = np.zeros((H, W), np.float32)
        b2 = np.zeros((H, W), np.float32)
        ph, pw = Y + 2 * R, X + 2 * R
        for k in range(Z):
            P = cv2.copyMakeBorder(sm[k], R, R, R, R, cv2.BORDER_CONSTANT, value=0)
            b1[:ph, :pw] = P
            np.multiply(P, P, out=b2[:ph, :pw])
            f1 = cv2.dft(b1, flags=0, nonzeroRows=ph)
            f2 = cv2.dft(b2, flags=0, nonzeroRows=ph)
            for c, (f, kf) in enumerate(((f1, kt_f), (f1, km_f), (f2, km_f))):
                r = cv2.idft(cv2.mulSpectrums(f, kf, 0, conjB=True), flags=cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE)
                M[c, k] = r[:Y, :X]
        return M

    def face_constants(self, Y: int, X: int) -> np.ndarray:
        """(3, Y, X) float32: Σm, Σmt, Σmt²/m of the template disc clipped to a Y × X slice.

        Equal to the whole disc's ``n1, st1, st21`` farther than the disc
        radius from the x-y faces (cached per slice size).
        """
        if self._face_key != (Y, X):
            with np.errstate(invalid="ignore", divide="ignore"):
                k2 = np.where(self.km > 0, self.kt.astype(np.float64) ** 2 / np.where(self.km > 0, self.km, 1.0), 0.0)
            one = np.ones((Y, X), np.float32)
            G = np.empty((3, Y, X), np.float32)
            for c, k in enumerate((self.km, self.kt, k2.astype(np.float32))):
                G[c] = cv2.filter2D(one, cv2.CV_32F, k, borderType=cv2.BORDER_CONSTANT)
            self._face, self._face_key = G, (Y, X)
        return self._face

    def axial_map(self, M: np.ndarray) -> np.ndarray:
        """Correlation (−1..1) of the short z-aligned cylinder (``w0`` slices) at every voxel."""
        out = self._buffer("axial", M.shape[1:])
        K._axial_corr(M, self.face_constants(*M.shape[2:]), self.kt.shape[0] // 2, self.n1, self.st1, self.st21,
                      self.w0, out)
        return out

    def peaks(self, C: np.ndarray, z_lo: int, z_hi: int, thresh: float):
        """Per-slice local maxima of ``C`` (slices z_lo..z_hi) with sub-voxel parabola fit."""
        r = self.peak_radius
        se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        zs, ys, xs = [], [], []
        for k in range(z_lo, z_hi):
            c = C[k]
            dil = cv2.dilate(c, se, borderType=cv2.BORDER_REFLECT)
            yy, xx = np.nonzero((c >= dil) & (c >= thresh))
            zs.append(np.full(len(yy), k, np.int64))
            ys.append(yy)
            xs.append(xx)
        z = np.concatenate(zs) if zs else np.zeros(0, np.int64)
        y = np.concatenate(ys).astype(np.int64) if ys else np.zeros(0, np.int64)
        x = np.concatenate(xs).astype(np.int64) if xs else np.zeros(0, np.int64)
        ny, nx = C.shape[1:]
        fy = _parabola(C, z, y, x, ny, axis=1)
        fx = _parabola(C, z, y, x, nx, axis=2)
        return z, y + fy, x + fx

    def orient_at(self, sm, M, z, y, x, refine=True, prior=None, prior_min=2.0):
        """Best correlation (−1..1), unit orientation (N, 3) and refined (y, x) at points.

        ``prior`` (N,) int64: an orientation index per point (-1: none) whose
        neighbourhood is searched instead of the whole set, unless its best
        correlation is below ``prior_min`` (−1..1). Returns also the index of
        the best orientation when ``prior`` is given.
        """
        n = len(z)
        c = np.empty(n, np.float64)
        d = np.empty(n, np.int64)
        dy = np.zeros(n, np.float64)
        dx = np.zeros(n, np.float64)
        o = self.orient
        if n == 0:
            out = (c, np.zeros((0, 3)), np.asarray(y, np.float64), np.asarray(x, np.float64))
            return out if prior is None else out + (d,)
        z = np.ascontiguousarray(z, np.int64)
        y = np.ascontiguousarray(y, np.float64)
        x = np.ascontiguousarray(x, np.float64)
        if self.direct:
            K._corr_direct(sm, z.astype(np.float64), y, x, self.offs, self.tw, self.ww, o.coarse, o.nb_start,
                           o.nb_idx, c, d)
            dirs = o.dirs[np.maximum(d, 0)]
            dirs[d < 0] = (0.0, 0.0, 1.0)
        else:
            tx = np.zeros(n)
            ty = np.zeros(n)
            K._corr_sheared(M, self.face_constants(*M.shape[2:]), self.kt.shape[0] // 2, self.t2_table, z, y, x, self.tx, self.ty, self.kk, self.kstep, o.coarse, o.nb_start,
                            o.nb_idx, self.n1, self.st1, self.st21, bool(refine), self.dstep,
                            np.full(n, -1, np.int64) if prior is None else np.ascontiguousarray(prior, np.int64),
                            self.pnb_start, self.pnb_idx, float(prior_min), c, d, dy, dx, tx, ty)
            dirs = np.column_stack([tx, ty, np.ones(n)])
            dirs /= np.linalg.norm(dirs, axis=1)[:, None]
        if prior is not None:
            return c, dirs, y + dy, x + dx, d
        return c, dirs, y + dy, x + dx


def _parabola(C, z, y, x, n, axis):
    if len(z) == 0:
        return np.zeros(0)
    lo = np.clip((y if axis == 1 else x) - 1, 0, n - 1)
    hi = np.clip((y if axis == 1 else x) + 1, 0, n - 1)
    if axis == 1:
        cm, c0, cp = C[z, lo, x], C[z, y, x], C[z, hi, x]
    else:
        cm, c0, cp = C[z, y, lo], C[z, y, x], C[z, y, hi]
    den = cm - 2 * c0 + cp
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(den < -1e-12, 0.5 * (cm - cp) / den, 0.0)
    return np.clip(s, -0.5, 0.5)


# --------------------------------------------------------------------------- public
def cylinder_correlation(volume, *, voxel_um: float, params: TrackParams | None = None, points_um=None):
    """XFiber's *Cylinder Correlation*: best template correlation and its orientation.

    Parameters
    ----------
    volume : (Z, Y, X) array of grey values (fibres bright)
        Held in memory; use :func:`track_fibres` to stream a large stack.
    voxel_um : float
        Voxel size in μm.
    params : TrackParams, optional
        Template (``cylinder_length_um``, radii), ``angular_sampling_deg``,
        ``orientation_cone_deg`` (90 = full hemisphere), ``smoothing_um``.
    points_um : (N, 3) array of float, optional
        Evaluate only at these (x, y, z) points in μm (z rounded to a slice).
        Without it every voxel is evaluated (cost ∝ voxels × orientations).

    Returns
    -------
    correlation : (Z, Y, X) or (N,) ndarray of float32
        Best correlation on the 0–100 scale (Pearson × 100, clipped at 0).
    direction : (Z, Y, X, 3) or (N, 3) ndarray of float32
        Unit orientation (x, y, z) of the best template, z >= 0.

    Examples
    --------
    >>> import numpy as np
    >>> v = np.zeros((20, 21, 21), np.float32)
    >>> yy, xx = np.mgrid[:21, :21]
    >>> v[:, (yy - 10) ** 2 + (xx - 10) ** 2 <= 25] = 1.0
    >>> c, d = cylinder_correlation(v, voxel_um=1.0, points_um=[[10, 10, 10]])
    >>> bool(c[0] > 90), bool(d[0, 2] > 0.99)
    (True, True)
    """
    vol = check_volume(volume)
    vs = check_positive(voxel_um, "voxel_um", "μm")
    params = params or TrackParams()
    eng = _Engine(params, vs)
    sm = eng.smooth(vol)
    M = eng.maps(sm) if not eng.direct else None
    Z, Y, X = vol.shape
    if points_um is None:
        zz, yy, xx = np.meshgrid(np.arange(Z), np.arange(Y), np.arange(X), indexing="ij")
        z, y, x = zz.ravel(), yy.ravel().astype(np.float64), xx.ravel().astype(np.float64)
    else:
        pts = np.asarray(points_um, dtype=np.float64).reshape(-1, 3) / vs
        if not np.all(np.isfinite(pts)):
            raise InputError("points_um contains NaN or infinite values")
        z = np.clip(np.round(pts[:, 2]), 0, Z - 1).astype(np.int64)
        y, x = pts[:, 1], pts[:, 0]
    c, dirs, _, _ = eng.orient_at(sm, M, z, y, x, refine=False)
    corr = (np.clip(c, 0.0, 1.0) * 100).astype(np.float32)
    dirs = dirs.astype(np.float32)
    if points_um is None:
        return corr.reshape(Z, Y, X), dirs.reshape(Z, Y, X, 3)
    return corr, dirs
