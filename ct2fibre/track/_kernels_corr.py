"""Numba kernels of the cylinder correlation (plain arrays in, results in preallocated arrays).

Two template evaluators share one normalised-correlation formula. For a
template ``t`` and a mask weight ``m`` over the mask cylinder (``m = 1/ρ``,
floored at 0.15 × the mask radius; 0 outside the mask), with
``n = Σm``, ``St = Σmt``, ``St2 = Σmt²`` and the image sums ``SI = ΣmI``,
``SI2 = ΣmI²``, ``STI = ΣmtI``::

    corr = (STI - St·SI/n) / sqrt((St2 - St²/n) · (SI2 - SI²/n))

(Pearson's correlation between template and grey values over the mask),
reported ×100 and clipped at 0.

* ``_corr_sheared`` (orientations within ~45° of z): the cylinder is a stack
  of in-slice discs shifted along the orientation, so its sums are sums of
  per-slice 2-D disc-filter maps (``A = I⋆mt``, ``B = I⋆m``, ``Q = I²⋆m``,
  stored as one (3, Z, Y, X) array) read by bilinear interpolation: cost per
  point and orientation is 12 loads per summed slice of the cylinder (≈ 25 slices for 20 μm at 0.81 μm)
  instead of one load per template voxel (≈ 3 000).
* ``_corr_direct`` (any orientation, e.g. the full hemisphere): samples the
  rotated 3-D template on a 1-voxel grid with trilinear interpolation;
  cost ∝ template voxels.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

#: fast-math without the no-NaN/no-Inf assumptions: NaN grey values (masked scans) keep
#: failing every comparison as in plain IEEE code; ~10 % less CPU in the orientation search
_FAST = {"contract", "arcp", "reassoc", "nsz", "afn"}


@njit(cache=True, inline="always", fastmath=_FAST, error_model="numpy")
def _pearson(sti, si, si2, n, st, st2):
    vt = st2 - st * st / n
    vi = si2 - si * si / n
    if vt <= 1e-12 or vi <= 1e-12 * n:
        return 0.0
    c = (sti - st * si / n) / math.sqrt(vt * vi)
    return c


#: least share of the mask cylinder inside the volume for a correlation at an x-y face
MIN_INSIDE = 0.4


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _sheared_one(M, G, R, T2, z, y, x, tx, ty, K, kstep, n1, st1, st21):
    """Correlation of the sheared template (axis through (z, y, x), shift (tx, ty) per slice).

    M : (3, Z, Y, X) float32 packed maps (A, B, Q) of the zero-padded slices;
    slices z−K..z+K every ``kstep`` are summed (bilinear in-slice interpolation,
    clamped at the faces). G : (3, Y, X) float32 the template constants Σm, Σmt,
    Σmt²/m over the part of the disc inside the slice; R : disc radius (voxels).
    Where the disc stays ≥ R from the x-y faces the constants are n1, st1,
    st21; nearer, the template is clipped to the volume and renormalised with
    G (fibres cut by a face), and the score is 0 when less than
    :data:`MIN_INSIDE` of the mask lies inside. T2 : (S+1, S+1) float64
    Σ(m·t)²/m of the template as bilinear interpolation at in-slice fraction
    (fy, fx) = (a/S, b/S) makes it: the interpolated sums are those of a
    mixture of the four shifted templates, whose Σmt²/m is smaller than the
    single template's; the correlation uses it (otherwise off-grid points of
    fibres only a few voxels wide score much lower).
    """
    nz, ny, nx = M.shape[1], M.shape[2], M.shape[3]
    sa = 0.0
    sb = 0.0
    sq = 0.0
    gn = 0.0
    gt = 0.0
    gt2 = 0.0
    t2 = 0.0
    S = T2.shape[0] - 1
    cnt = 0
    sy = abs(ty) * K
    sx = abs(tx) * K
    edge = y - sy < R or y + sy > ny - 1 - R or x - sx < R or x + sx > nx - 1 - R
    k = -K
    while k <= K:
        zz = z + k
        if 0 <= zz < nz:
            yy = y + ty * k
            xx = x + tx * k
            if yy < 0.0:
                yy = 0.0
            elif yy > ny - 1.0:
                yy = ny - 1.0
            if xx < 0.0:
                xx = 0.0
            elif xx > nx - 1.0:
                xx = nx - 1.0
            y0 = min(int(yy), max(ny - 2, 0))
            x0 = min(int(xx), max(nx - 2, 0))
            y1 = min(y0 + 1, ny - 1)
            x1 = min(x0 + 1, nx - 1)
            fy = yy - y0
            fx = xx - x0
            w00 = (1.0 - fy) * (1.0 - fx)
            w01 = (1.0 - fy) * fx
            w10 = fy * (1.0 - fx)
            w11 = fy * fx
            sa += w00 * M[0, zz, y0, x0] + w01 * M[0, zz, y0, x1] + w10 * M[0, zz, y1, x0] + w11 * M[0, zz, y1, x1]
            sb += w00 * M[1, zz, y0, x0] + w01 * M[1, zz, y0, x1] + w10 * M[1, zz, y1, x0] + w11 * M[1, zz, y1, x1]
            sq += w00 * M[2, zz, y0, x0] + w01 * M[2, zz, y0, x1] + w10 * M[2, zz, y1, x0] + w11 * M[2, zz, y1, x1]
            t2 += T2[int(fy * S + 0.5), int(fx * S + 0.5)]
            if edge:
                gn += w00 * G[0, y0, x0] + w01 * G[0, y0, x1] + w10 * G[0, y1, x0] + w11 * G[0, y1, x1]
                gt += w00 * G[1, y0, x0] + w01 * G[1, y0, x1] + w10 * G[1, y1, x0] + w11 * G[1, y1, x1]
                gt2 += w00 * G[2, y0, x0] + w01 * G[2, y0, x1] + w10 * G[2, y1, x0] + w11 * G[2, y1, x1]
            cnt += 1
        k += kstep
    if cnt == 0:
        return 0.0
    if edge:
        if gn < MIN_INSIDE * cnt * n1:
            return 0.0
        return _pearson(sa, sb, sq, gn, gt, gt2)
    return _pearson(sa, sb, sq, cnt * n1, cnt * st1, t2)


@njit(cache=True)
def _parab(cm, c0, cp, h):
    den = cm - 2.0 * c0 + cp
    if den < -1e-12:
        s = 0.5 * h * (cm - cp) / den
        if s > h:
            s = h
        elif s < -h:
            s = -h
        return s
    return 0.0


@njit(parallel=True, cache=True, fastmath=_FAST, error_model="numpy")
def _corr_sheared(M, G, R, T2, pz, py, px, tx, ty, kk, kstep, coarse, nb_start, nb_idx,
                  n1, st1, st21, refine, dstep, prior, pnb_start, pnb_idx, prior_min,
                  out_c, out_d, out_dy, out_dx, out_tx, out_ty):
    """Best orientation per point on the sheared-disc-stack template.

    M : (3, Z, Y, X) float32 packed per-slice disc-filter maps (A, B, Q);
    G, R, T2 : in-slice template constants, disc radius and the interpolated
    template's Σmt²/m table (see :func:`_sheared_one`).
    pz : (N,) int64 slice; py, px : (N,) float64 in-slice position (voxels).
    tx, ty : (D,) float64 shift per slice of each orientation; kk : (D,) int64
    half-length in slices; kstep : slice stride of the sum. coarse : (Dc,)
    int64 orientation indices evaluated first (all of them for an exhaustive
    search); nb_start/nb_idx : CSR list of the fine orientations around each
    coarse one (``nb_start`` of length 1 = exhaustive).
    refine : fit parabolas to the correlation at ±0.5 voxel in x and y (sub-voxel
    centre) and at ±dstep in the shifts tx, ty (sub-sampling orientation).
    Outputs: out_c (N,) correlation in [-1, 1]; out_d (N,) orientation index;
    out_dy, out_dx (N,) sub-voxel shift of the peak; out_tx, out_ty (N,)
    refined shifts per slice. prior : (N,) int64 orientation index known for the
    point (the best one of the same fibre a slice away) or -1; with a prior only
    the orientations ``pnb_idx[pnb_start[p]:pnb_start[p+1]]`` near it are
    evaluated, and the full search runs when their best is below ``prior_min``.
    With a neighbour list the coarse orientations are
    ranked on every second summed slice (stride 2·kstep) and the best one rescored
    at kstep. Cost O(N · (Dc/2 + neighbours + 11) · 2K / kstep).
    """
    N = pz.shape[0]
    ncoarse = coarse.shape[0]
    for i in prange(N):
        best = -2.0
        bi = -1
        bc = 0
        z = pz[i]
        y = py[i]
        x = px[i]
        two_stage = nb_start.shape[0] > 1
        pr = prior[i]
        if pr >= 0:
            for b in range(pnb_start[pr], pnb_start[pr + 1]):
                d = pnb_idx[b]
                c = _sheared_one(M, G, R, T2, z, y, x, tx[d], ty[d], kk[d], kstep, n1, st1, st21)
                if c > best:
                    best = c
                    bi = d
            if best < prior_min:  # the prior does not fit (another fibre, a bend): full search
                best = -2.0
                bi = -1
        if bi < 0:
            # coarse stage on every second summed slice (ranking only), then rescored at full stride
            ks = 2 * kstep if two_stage else kstep
            for a in range(ncoarse):
                d = coarse[a]
                c = _sheared_one(M, G, R, T2, z, y, x, tx[d], ty[d], kk[d], ks, n1, st1, st21)
                if c > best:
                    best = c
                    bi = d
                    bc = a
            if two_stage and bi >= 0:
                best = _sheared_one(M, G, R, T2, z, y, x, tx[bi], ty[bi], kk[bi], kstep, n1, st1, st21)
            if two_stage:
                for b in range(nb_start[bc], nb_start[bc + 1]):
                    d = nb_idx[b]
                    c = _sheared_one(M, G, R, T2, z, y, x, tx[d], ty[d], kk[d], kstep, n1, st1, st21)
                    if c > best:
                        best = c
                        bi = d
        out_d[i] = bi
        out_dy[i] = 0.0
        out_dx[i] = 0.0
        if bi < 0:
            out_c[i] = best
            out_tx[i] = 0.0
            out_ty[i] = 0.0
            continue
        btx = tx[bi]
        bty = ty[bi]
        K = kk[bi]
        if refine:
            # orientation: parabola in tx and ty
            cm = _sheared_one(M, G, R, T2, z, y, x, btx - dstep, bty, K, kstep, n1, st1, st21)
            cp = _sheared_one(M, G, R, T2, z, y, x, btx + dstep, bty, K, kstep, n1, st1, st21)
            btx += _parab(cm, best, cp, dstep)
            cm = _sheared_one(M, G, R, T2, z, y, x, btx, bty - dstep, K, kstep, n1, st1, st21)
            cp = _sheared_one(M, G, R, T2, z, y, x, btx, bty + dstep, K, kstep, n1, st1, st21)
            c0 = _sheared_one(M, G, R, T2, z, y, x, btx, bty, K, kstep, n1, st1, st21)
            bty += _parab(cm, c0, cp, dstep)
            c0 = _sheared_one(M, G, R, T2, z, y, x, btx, bty, K, kstep, n1, st1, st21)
            if c0 > best:
                best = c0
            else:
                btx = tx[bi]
                bty = ty[bi]
            # centre: parabola in x and y
            h = 0.5
            cxm = _sheared_one(M, G, R, T2, z, y, x - h, btx, bty, K, kstep, n1, st1, st21)
            cxp = _sheared_one(M, G, R, T2, z, y, x + h, btx, bty, K, kstep, n1, st1, st21)
            cym = _sheared_one(M, G, R, T2, z, y - h, x, btx, bty, K, kstep, n1, st1, st21)
            cyp = _sheared_one(M, G, R, T2, z, y + h, x, btx, bty, K, kstep, n1, st1, st21)
            out_dx[i] = _parab(cxm, best, cxp, h)
            out_dy[i] = _parab(cym, best, cyp, h)
        out_c[i] = best
        out_tx[i] = btx
        out_ty[i] = bty


@njit(cache=True, inline="always")
def _trilin(V, z, y, x):
    nz, ny, nx = V.shape
    if z < 0.0 or y < 0.0 or x < 0.0 or z > nz - 1.0 or y > ny - 1.0 or x > nx - 1.0:
        return np.nan
    z0 = min(int(z), max(nz - 2, 0))
    y0 = min(int(y), max(ny - 2, 0))
    x0 = min(int(x), max(nx - 2, 0))
    z1 = min(z0 + 1, nz - 1)
    y1 = min(y0 + 1, ny - 1)
    x1 = min(x0 + 1, nx - 1)
    fz = z - z0
    fy = y - y0
    fx = x - x0
    c00 = V[z0, y0, x0] * (1 - fx) + V[z0, y0, x1] * fx
    c01 = V[z0, y1, x0] * (1 - fx) + V[z0, y1, x1] * fx
    c10 = V[z1, y0, x0] * (1 - fx) + V[z1, y0, x1] * fx
    c11 = V[z1, y1, x0] * (1 - fx) + V[z1, y1, x1] * fx
    return (c00 * (1 - fy) + c01 * fy) * (1 - fz) + (c10 * (1 - fy) + c11 * fy) * fz


@njit(parallel=True, cache=True)
def _corr_direct(V, pz, py, px, offs, tw, ww, coarse, nb_start, nb_idx, out_c, out_d):
    """Best orientation per point on the rotated 3-D template.

    V : (Z, Y, X) float32 smoothed grey values. pz, py, px : (N,) float64.
    offs : (D, S, 3) float32 (dz, dy, dx) sample offsets of each orientation
    (a 1-voxel grid over the mask cylinder); tw : (S,) float64 template value
    per sample; ww : (S,) float64 weight per sample. Samples outside the volume are skipped. Outputs as
    :func:`_corr_sheared`. Cost O(N · D · S).
    """
    N = pz.shape[0]
    S = tw.shape[0]
    ncoarse = coarse.shape[0]
    for i in prange(N):
        best = -2.0
        bi = -1
        bc = 0
        nfine = nb_start.shape[0] > 1
        for phase in range(2):
            if phase == 0:
                lo = 0
                hi = ncoarse
            else:
                if not nfine:
                    break
                lo = nb_start[bc]
                hi = nb_start[bc + 1]
            for a in range(lo, hi):
                d = coarse[a] if phase == 0 else nb_idx[a]
                n = 0.0
                st = 0.0
                st2 = 0.0
                si = 0.0
                si2 = 0.0
                sti = 0.0
                for s in range(S):
                    v = _trilin(V, pz[i] + offs[d, s, 0], py[i] + offs[d, s, 1], px[i] + offs[d, s, 2])
                    if v != v:
                        continue
                    t = tw[s]
                    w = ww[s]
                    n += w
                    st += w * t
                    st2 += w * t * t
                    si += w * v
                    si2 += w * v * v
                    sti += w * t * v
                if n < 4:
                    continue
                c = _pearson(sti, si, si2, n, st, st2)
                if c > best:
                    best = c
                    bi = d
                    if phase == 0:
                        bc = a
        out_c[i] = best
        out_d[i] = bi


@njit(cache=True, inline="always", fastmath=_FAST, error_model="numpy")
def _face_pearson(sa, sb, sq, cnt, g0, g1, g2, gmin):
    """Correlation with the per-slice sums g0, g1, g2 of the clipped disc (0 below gmin inside)."""
    if g0 < gmin:
        return 0.0
    return _pearson(sa, sb, sq, cnt * g0, cnt * g1, cnt * g2)


@njit(parallel=True, cache=True, fastmath=_FAST, error_model="numpy")
def _axial_corr(M, G, R, n1, st1, st21, w, out):
    """Correlation of a z-aligned cylinder of ``w`` slices (odd) centred at every voxel.

    M : (3, Z, Y, X) maps; G : (3, Y, X) in-slice template constants (Σm, Σmt,
    Σmt²/m of the disc clipped to the slice), read within the disc radius R of
    the x-y faces (n1, st1, st21 elsewhere); out : (Z, Y, X) float32. Near the
    z faces the cylinder is truncated to the slices present, near the x-y faces
    the disc is clipped (0 where less than :data:`MIN_INSIDE` of it is inside). Running sums along z, one
    image row at a time (contiguous in x): O(voxels).
    """
    Z, Y, X = M.shape[1], M.shape[2], M.shape[3]
    h = w // 2
    gmin = MIN_INSIDE * n1
    for y in prange(Y):
        sa = np.zeros(X)
        sb = np.zeros(X)
        sq = np.zeros(X)
        cnt = 0
        for k in range(min(h, Z)):
            for x in range(X):
                sa[x] += M[0, k, y, x]
                sb[x] += M[1, k, y, x]
                sq[x] += M[2, k, y, x]
            cnt += 1
        for z in range(Z):
            add = z + h
            if add < Z:
                for x in range(X):
                    sa[x] += M[0, add, y, x]
                    sb[x] += M[1, add, y, x]
                    sq[x] += M[2, add, y, x]
                cnt += 1
            rem = z - h - 1
            if rem >= 0:
                for x in range(X):
                    sa[x] -= M[0, rem, y, x]
                    sb[x] -= M[1, rem, y, x]
                    sq[x] -= M[2, rem, y, x]
                cnt -= 1
            # interior columns with the constants (a branch-free, vectorisable loop), the
            # columns and rows within R of a face with the clipped disc's sums
            if y < R or y >= Y - R or 2 * R > X:
                xa = X
                xb = X
            else:
                xa = R
                xb = X - R
            cn = cnt * n1
            ct = cnt * st1
            ct2 = cnt * st21
            for x in range(xa, xb):
                out[z, y, x] = _pearson(sa[x], sb[x], sq[x], cn, ct, ct2)
            for x in range(0, xa):
                out[z, y, x] = _face_pearson(sa[x], sb[x], sq[x], cnt, G[0, y, x], G[1, y, x], G[2, y, x], gmin)
            for x in range(xb, X):
                out[z, y, x] = _face_pearson(sa[x], sb[x], sq[x], cnt, G[0, y, x], G[1, y, x], G[2, y, x], gmin)
