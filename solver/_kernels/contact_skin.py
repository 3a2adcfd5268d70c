"""Numba kernels of the contact's Verlet skin test (:mod:`solver.contact`).

The motion since the last build is compared with maps of the whole model (translations, the
least-squares affine fit, the affine fit plus a piecewise-linear field along the yarn axis);
what a map leaves per node and element (the residuals) bounds how much closer two segments
can have come, and the margins per element (:func:`_credit_margins`) decide whether the pair
list still holds.

Every pass over the nodes or elements runs over ``_N_PARTS`` fixed ranges: sums are taken per
range and added in range order, minima and maxima combined after. The ``parallel`` flag runs
the ranges over numba threads (the ``*_par`` twins of the same bodies), with the same result
bit for bit as serial, whatever the number of threads. A step of the 15 mm ring-spun yarn runs
the test on 288k nodes and elements every step (``benchmarks/bench_yarn_tension.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange  # noqa: F401  (prange: serial range in the serial kernels)

from ._twin import parallel_twin

#: fixed node / element ranges of every pass (the same sums serial or threaded)
_N_PARTS = 16
#: the skin bound must exceed this fraction of the skin (round-off)
_SKIN_TOL = 1e-9


@njit(cache=True, inline="always")
def _part(n, t):
    """Range ``t`` of ``_N_PARTS`` over ``0 .. n``: ``(lo, hi)``."""
    return (t * n) // _N_PARTS, ((t + 1) * n) // _N_PARTS


@njit(cache=True)
def _moment_parts(x, x_ref, xc, cross, pmom, pm0):
    """The moments of :func:`_displacement_moments` per node range ``t`` into ``pmom[t]`` (6, 3)
    and ``pm0[t]`` (``prange``: threads in ``_moment_parts_par``)."""
    n = x.shape[0]
    for t in prange(_N_PARTS):
        lo, hi = _part(n, t)
        c00 = c01 = c02 = c10 = c11 = c12 = c20 = c21 = c22 = 0.0
        s0 = s1 = s2 = 0.0
        l0 = l1 = l2 = np.inf
        h0 = h1 = h2 = -np.inf
        m0 = 0.0
        for q in range(lo, hi):
            u0 = x[q, 0] - x_ref[q, 0]
            u1 = x[q, 1] - x_ref[q, 1]
            u2 = x[q, 2] - x_ref[q, 2]
            if cross:
                r0 = x_ref[q, 0] - xc[0]
                r1 = x_ref[q, 1] - xc[1]
                r2 = x_ref[q, 2] - xc[2]
                c00 += r0 * u0
                c01 += r0 * u1
                c02 += r0 * u2
                c10 += r1 * u0
                c11 += r1 * u1
                c12 += r1 * u2
                c20 += r2 * u0
                c21 += r2 * u1
                c22 += r2 * u2
            s0 += u0
            s1 += u1
            s2 += u2
            l0 = min(l0, u0)
            l1 = min(l1, u1)
            l2 = min(l2, u2)
            h0 = max(h0, u0)
            h1 = max(h1, u1)
            h2 = max(h2, u2)
            m0 = max(m0, u0 * u0 + u1 * u1 + u2 * u2)
        pmom[t, 0, 0] = c00
        pmom[t, 0, 1] = c01
        pmom[t, 0, 2] = c02
        pmom[t, 1, 0] = c10
        pmom[t, 1, 1] = c11
        pmom[t, 1, 2] = c12
        pmom[t, 2, 0] = c20
        pmom[t, 2, 1] = c21
        pmom[t, 2, 2] = c22
        pmom[t, 3, 0] = s0
        pmom[t, 3, 1] = s1
        pmom[t, 3, 2] = s2
        pmom[t, 4, 0] = l0
        pmom[t, 4, 1] = l1
        pmom[t, 4, 2] = l2
        pmom[t, 5, 0] = h0
        pmom[t, 5, 1] = h1
        pmom[t, 5, 2] = h2
        pm0[t] = m0


#: :func:`_moment_parts` over numba threads.
_moment_parts_par = parallel_twin(_moment_parts, "_moment_parts_par")


@njit(cache=True)
def _displacement_moments(x, x_ref, xc, out, cross, parallel=False):
    """Moments of the node displacements ``u = x - x_ref`` for the affine fit of the skin test.

    ``out`` (6, 3) receives ``sum (x_ref - xc) u^T`` (rows 0-2, only if ``cross``, else 0),
    ``sum u`` (row 3) and the componentwise min and max of u (rows 4, 5). Returns the largest
    ``|u|^2`` [m^2]. ``parallel``: the node ranges over threads (the same result).
    """
    pmom = np.empty((_N_PARTS, 6, 3))
    pm0 = np.empty(_N_PARTS)
    if parallel:
        _moment_parts_par(x, x_ref, xc, cross, pmom, pm0)
    else:
        _moment_parts(x, x_ref, xc, cross, pmom, pm0)
    for a in range(4):
        for b in range(3):
            out[a, b] = 0.0
    for b in range(3):
        out[4, b] = np.inf
        out[5, b] = -np.inf
    m0 = 0.0
    for t in range(_N_PARTS):
        for b in range(3):
            for a in range(4):
                out[a, b] += pmom[t, a, b]
            out[4, b] = min(out[4, b], pmom[t, 4, b])
            out[5, b] = max(out[5, b], pmom[t, 5, b])
        m0 = max(m0, pm0[t])
    return m0


@njit(cache=True, inline="always")
def _affine_residual(x, x_ref, xc, at, b, q, d):
    """Component d of node q's residual ``u - (x_ref - xc) at - b`` for the map (at, b) [m]."""
    return (x[q, d] - x_ref[q, d] - b[d] - (x_ref[q, 0] - xc[0]) * at[0, d]
            - (x_ref[q, 1] - xc[1]) * at[1, d] - (x_ref[q, 2] - xc[2]) * at[2, d])


@njit(cache=True, inline="always")
def _residual2(x, x_ref, xc, at, b, q):
    """Squared residual ``|u - (x_ref - xc) at - b|^2`` of node q for the map (at, b)."""
    r2 = 0.0
    for d in range(3):
        r = _affine_residual(x, x_ref, xc, at, b, q, d)
        r2 += r * r
    return r2


@njit(cache=True)
def _residual_max_parts(x, x_ref, xc, maps_at, maps_b, pmax):
    """Largest squared residual per node range ``t`` and map ``m`` into ``pmax[t, m]``
    (``prange``: threads in ``_residual_max_parts_par``)."""
    n = x.shape[0]
    for t in prange(_N_PARTS):
        lo, hi = _part(n, t)
        for m in range(maps_at.shape[0]):
            at = maps_at[m]  # (views taken once per map: a view per node cost more than the arithmetic)
            b = maps_b[m]
            worst = 0.0
            for q in range(lo, hi):
                worst = max(worst, _residual2(x, x_ref, xc, at, b, q))
            pmax[t, m] = worst


#: :func:`_residual_max_parts` over numba threads.
_residual_max_parts_par = parallel_twin(_residual_max_parts, "_residual_max_parts_par")


@njit(cache=True)
def _map_residual_max(x, x_ref, xc, maps_at, maps_b, out, parallel=False):
    """Largest squared residual of the node displacements for each of several affine maps.

    Map m predicts ``u = (x_ref - xc) maps_at[m] + maps_b[m]``; ``out[m]`` receives
    ``max_q |u_q - prediction|^2`` [m^2] (see :func:`_map_residuals`).
    """
    pmax = np.empty((_N_PARTS, maps_at.shape[0]))
    if parallel:
        _residual_max_parts_par(x, x_ref, xc, maps_at, maps_b, pmax)
    else:
        _residual_max_parts(x, x_ref, xc, maps_at, maps_b, pmax)
    for m in range(maps_at.shape[0]):
        out[m] = pmax[:, m].max()


@njit(cache=True)
def _map_residuals(x, x_ref, xc, at, b, elements, node_disp, out_el):
    """Residual displacement of each node [m] into ``node_disp`` (N,) and the largest of each
    element's two nodes into ``out_el`` (E,), for the map ``u = (x_ref - xc) at + b``
    (``prange``: threads in ``_map_residuals_par``).

    With ``F = I + at^T`` every point of a segment (linear interpolation) sits at
    ``F X + c + r`` with ``|r|`` at most its element's value: the skin bound of
    ``solver.contact`` (a pair's gap is at least ``sigma_min(F) (g_ref + R) - R - r_i - r_j``).
    """
    for q in prange(x.shape[0]):
        node_disp[q] = np.sqrt(_residual2(x, x_ref, xc, at, b, q))
    for e in prange(elements.shape[0]):
        out_el[e] = max(node_disp[elements[e, 0]], node_disp[elements[e, 1]])


#: :func:`_map_residuals` over numba threads.
_map_residuals_par = parallel_twin(_map_residuals, "_map_residuals_par")


@njit(cache=True)
def _lsq_map(x, x_ref, xc, minv, mom, at, b, parallel=False):
    """Least-squares affine fit ``u = (x_ref - xc) at + b`` of the node displacements since the
    build into ``at`` (3, 3), ``b`` (3,); ``mom`` (6, 3) receives :func:`_displacement_moments`.
    Returns ``(largest |u|^2 [m^2], sigma)``, sigma the smallest singular value of ``I + at^T``
    (slightly lowered for the round-off of the eigenvalue)."""
    n = x.shape[0]
    m0 = _displacement_moments(x, x_ref, xc, mom, True, parallel)
    for d in range(3):
        b[d] = mom[3, d] / n if n > 0 else 0.0
        for a in range(3):
            acc = 0.0
            for c in range(3):
                acc += minv[a, c] * mom[c, d]
            at[a, d] = acc
    f = np.eye(3)
    for a in range(3):
        for d in range(3):
            f[a, d] += at[a, d]
    lam = np.linalg.eigvalsh(f.T @ f)
    return m0, np.sqrt(max(lam[0], 0.0)) * (1.0 - 1e-12)


@njit(cache=True)
def _slab_parts(x, x_ref, xc, at, b, axis, z0, h, n_slab, slab, wt, zr, pdg, pof, prhs):
    """Each node's slab, hat weight and axial coordinate at the build (``slab``, ``wt``, ``zr``),
    and per node range ``t`` the normal equations of the axial field's knot values: diagonal
    ``pdg[t]``, off-diagonal ``pof[t]`` (k1,) and right-hand side ``prhs[t]`` (k1, 3) of what
    the affine map (at, b) leaves (``prange``: threads in ``_slab_parts_par``)."""
    n = x.shape[0]
    for t in prange(_N_PARTS):
        lo, hi = _part(n, t)
        dg = pdg[t]
        of = pof[t]
        rhs = prhs[t]
        dg[:] = 0.0
        of[:] = 0.0
        rhs[:] = 0.0
        for q in range(lo, hi):
            z = 0.0
            for d in range(3):
                z += (x_ref[q, d] - xc[d]) * axis[d]
            s = (z - z0) / h
            k = min(max(int(np.floor(s)), 0), n_slab - 1)
            w = min(max(s - k, 0.0), 1.0)
            slab[q] = k
            wt[q] = w
            zr[q] = z
            dg[k] += (1.0 - w) * (1.0 - w)
            dg[k + 1] += w * w
            of[k] += w * (1.0 - w)
            for d in range(3):
                r = _affine_residual(x, x_ref, xc, at, b, q, d)
                rhs[k, d] += (1.0 - w) * r
                rhs[k + 1, d] += w * r


#: :func:`_slab_parts` over numba threads.
_slab_parts_par = parallel_twin(_slab_parts, "_slab_parts_par")


@njit(cache=True)
def _axial_residuals(x, x_ref, xc, at, b, slab, wt, zr, u_k, slope, spread, elements, node_disp, out_el):
    """The residuals of the affine map (at, b) plus the axial field (knot values ``u_k``) per node
    into ``node_disp`` and per element, with the chord term of :func:`_axial_map_residuals`, into
    ``out_el`` (``prange``: threads in ``_axial_residuals_par``)."""
    for q in prange(x.shape[0]):
        k = slab[q]
        w = wt[q]
        r2 = 0.0
        for d in range(3):
            r = _affine_residual(x, x_ref, xc, at, b, q, d) - (1.0 - w) * u_k[k, d] - w * u_k[k + 1, d]
            r2 += r * r
        node_disp[q] = np.sqrt(r2)
    for e in prange(elements.shape[0]):
        p = elements[e, 0]
        q = elements[e, 1]
        ka = slab[p]
        kb = slab[q]
        dev = 0.0
        if ka != kb:
            if abs(ka - kb) == 1:
                s2 = 0.0
                for d in range(3):
                    s2 += (slope[ka, d] - slope[kb, d]) ** 2
                jump = np.sqrt(s2)
            else:
                jump = 2.0 * spread
            dev = 0.25 * abs(zr[q] - zr[p]) * jump * (1.0 + 1e-12)
        out_el[e] = max(node_disp[p], node_disp[q]) + dev


#: :func:`_axial_residuals` over numba threads.
_axial_residuals_par = parallel_twin(_axial_residuals, "_axial_residuals_par")


@njit(cache=True)
def _axial_map_residuals(x, x_ref, xc, minv, axis, z0, h, n_slab, elements, node_disp, out_el, mom, parallel=False):
    """Residuals of the motion since the build for an affine map plus a piecewise-linear axial field.

    The map is ``phi(X) = X + (X - xc) at + b + U(Z)``, ``Z = (X - xc) . axis`` and ``U`` linear
    in Z on each of ``n_slab`` slabs ``[z0 + k h, z0 + (k + 1) h]`` (continuous, knot values
    ``U_k``): the least-squares affine fit first (:func:`_lsq_map`), then ``U`` fitted to what it
    leaves (least squares in the hat functions with a small first-difference penalty, so empty
    slabs interpolate). It follows a stretch that is not uniform along the yarn (a strain wave
    of the pulled ends), where one affine map leaves the bulk of the elements with residuals ~5x
    larger (3 mm ring-spun yarn at 15 %, slabs of five elements: median 0.10 against 0.013 um per
    rebuild interval).

    Bound: for any two points ``phi(P) - phi(Q) = (I + at^T + W axis^T)(P - Q)`` with W the mean
    slope of U between ``Z_Q`` and ``Z_P``, a convex combination of the slab slopes ``W_k``; so
    ``|phi(P) - phi(Q)| >= sigma |P - Q|`` with ``sigma = sigma_min(I + at^T + Wm axis^T) - max_k
    |W_k - Wm|`` (Wm the slopes' midrange). Along a segment the map is not linear where the
    segment crosses a knot: its points sit off the chord of their nodes' images by at most
    ``|dZ| / 4`` times the spread of the slopes it spans (slabs ``k_a .. k_b``: ``|W_kb - W_ka|``
    when adjacent, else twice the largest ``|W_k - Wm|``), added to the element's residual.

    Fills ``node_disp`` (N,) (node residuals [m]) and ``out_el`` (E,) (the largest of each
    element's two plus its chord term [m]); ``mom`` (6, 3) scratch. Returns sigma.
    ``parallel``: the passes over nodes and elements over threads (the same result).
    """
    n = x.shape[0]
    at = np.zeros((3, 3))
    b = np.zeros(3)
    _lsq_map(x, x_ref, xc, minv, mom, at, b, parallel)
    k1 = n_slab + 1
    slab = np.empty(n, np.int64)  # each node's slab, hat weight and axial coordinate at the build
    wt = np.empty(n)
    zr = np.empty(n)
    pdg = np.empty((_N_PARTS, k1))
    pof = np.empty((_N_PARTS, k1))
    prhs = np.empty((_N_PARTS, k1, 3))
    if parallel:
        _slab_parts_par(x, x_ref, xc, at, b, axis, z0, h, n_slab, slab, wt, zr, pdg, pof, prhs)
    else:
        _slab_parts(x, x_ref, xc, at, b, axis, z0, h, n_slab, slab, wt, zr, pdg, pof, prhs)
    dg = np.zeros(k1)
    of = np.zeros(k1)
    rhs = np.zeros((k1, 3))
    for t in range(_N_PARTS):
        for k in range(k1):
            dg[k] += pdg[t, k]
            of[k] += pof[t, k]
            for d in range(3):
                rhs[k, d] += prhs[t, k, d]
    lam = 1e-3 * max(n / k1, 1.0)  # first-difference penalty: lam (U_k+1 - U_k)^2
    for k in range(n_slab):
        dg[k] += lam
        dg[k + 1] += lam
        of[k] -= lam
    for k in range(k1):
        dg[k] += 1e-12 * lam  # (the constant mode, if every node is gone)
    # tridiagonal solve (Thomas; symmetric positive definite)
    cp = np.zeros(k1)
    u_k = rhs.copy()
    piv = dg[0]
    cp[0] = of[0] / piv
    for d in range(3):
        u_k[0, d] /= piv
    for k in range(1, k1):
        piv = dg[k] - of[k - 1] * cp[k - 1]
        cp[k] = of[k] / piv if k < n_slab else 0.0
        for d in range(3):
            u_k[k, d] = (u_k[k, d] - of[k - 1] * u_k[k - 1, d]) / piv
    for k in range(n_slab - 1, -1, -1):
        for d in range(3):
            u_k[k, d] -= cp[k] * u_k[k + 1, d]
    # slab slopes, their midrange and spread
    slope = np.empty((n_slab, 3))
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for k in range(n_slab):
        for d in range(3):
            slope[k, d] = (u_k[k + 1, d] - u_k[k, d]) / h
            lo[d] = min(lo[d], slope[k, d])
            hi[d] = max(hi[d], slope[k, d])
    wm = 0.5 * (lo + hi)
    spread = 0.0
    for k in range(n_slab):
        s2 = 0.0
        for d in range(3):
            s2 += (slope[k, d] - wm[d]) ** 2
        spread = max(spread, np.sqrt(s2))
    f = np.eye(3)
    for a in range(3):
        for d in range(3):
            f[d, a] += at[a, d] + wm[d] * axis[a]
    ev = np.linalg.eigvalsh(f.T @ f)
    sigma = np.sqrt(max(ev[0], 0.0)) * (1.0 - 1e-12) - spread
    # residuals per node, then per element with the chord term
    if parallel:
        _axial_residuals_par(x, x_ref, xc, at, b, slab, wt, zr, u_k, slope, spread, elements, node_disp, out_el)
    else:
        _axial_residuals(x, x_ref, xc, at, b, slab, wt, zr, u_k, slope, spread, elements, node_disp, out_el)
    return sigma


@njit(cache=True)
def _affine_skin_test(x, x_ref, xc, minv, skin, r_hi, r_lo, elements, node_disp, out_el, mom, parallel=False):
    """Verlet skin test relative to the best of three maps of the motion since the build.

    Every point of a segment sits at ``F X + c + r(X)`` with X its position at the build and
    ``|r|`` at most its element's largest node residual, for any affine map. So two segments
    whose centrelines were ``d0`` apart are now at least ``sigma d0 - rho_i - rho_j`` apart
    (``sigma`` the smallest singular value of F), and a gap ``g0`` becomes at least
    ``sigma (g0 + R) - R - rho_i - rho_j`` (``R = r_i + r_j``). A pair missing from the list had
    ``g0 > skin``, so none can touch while

        ``sigma skin - max(1 - sigma, 0) R_hi + max(sigma - 1, 0) R_lo - 2 rho_max > 0``

    (``R_hi``, ``R_lo`` the largest and smallest ``r_i + r_j``). Maps tried: ``F = I`` with c = 0,
    ``F = I`` with c the centre of the displacements' box (a common translation), and the
    least-squares affine fit ``u = (X - xc) at + b`` (a uniform stretch with lateral contraction:
    what a pulled yarn does), the fit only once the translations fail (cost: most steps need
    just the translations' passes). The one with the largest bound is kept: ``node_disp`` (N,) and
    ``out_el`` (E,) receive its residuals per node and per element (the per-pair skip bounds of
    :func:`solver._kernels.contact._pair_forces`).

    Parameters
    ----------
    xc : (3,) centroid of x_ref [m]; minv : (3, 3) pseudo-inverse of ``sum (X - xc)(X - xc)^T``.
    skin, r_hi, r_lo : [m]; mom : (6, 3) scratch.
    parallel : the passes over nodes and elements over numba threads (the same result).

    Returns
    -------
    (bound_m, sigma) : the skin bound above [m] (rebuild when it is not positive) and the
    kept map's sigma (1 for the translations).
    """
    n = x.shape[0]
    maps_at = np.zeros((2, 3, 3))
    maps_b = np.zeros((2, 3))
    # first the translations alone (as cheap as a translation-only test): most steps end here
    m0 = _displacement_moments(x, x_ref, xc, mom, False, parallel)
    for d in range(3):
        maps_b[0, d] = 0.5 * (mom[4, d] + mom[5, d]) if n > 0 else 0.0
    res2 = np.zeros(2)
    _map_residual_max(x, x_ref, xc, maps_at[:1], maps_b[:1], res2, parallel)
    rho = np.sqrt(min(m0, res2[0]))
    pick = 0
    best = skin - 2.0 * rho
    sigma = 1.0
    if best > _SKIN_TOL * skin:
        pick = 0 if m0 <= res2[0] else 1  # (the same choice as below)
    else:
        m0, sig_aff = _lsq_map(x, x_ref, xc, minv, mom, maps_at[1], maps_b[1], parallel)
        for d in range(3):
            maps_b[0, d] = 0.5 * (mom[4, d] + mom[5, d]) if n > 0 else 0.0
        _map_residual_max(x, x_ref, xc, maps_at, maps_b, res2, parallel)
        best = -np.inf
        for m in range(3):
            sg = 1.0 if m < 2 else sig_aff
            rho = np.sqrt(m0 if m == 0 else res2[m - 1])
            bd = sg * skin - max(1.0 - sg, 0.0) * r_hi + max(sg - 1.0, 0.0) * r_lo - 2.0 * rho
            if bd > best:
                best = bd
                pick = m
                sigma = sg
    if pick == 0:
        maps_b[0, 0] = 0.0
        maps_b[0, 1] = 0.0
        maps_b[0, 2] = 0.0
    k = 1 if pick == 2 else 0
    if parallel:
        _map_residuals_par(x, x_ref, xc, maps_at[k], maps_b[k], elements, node_disp, out_el)
    else:
        _map_residuals(x, x_ref, xc, maps_at[k], maps_b[k], elements, node_disp, out_el)
    return best, sigma


@njit(cache=True)
def _margin_parts(credit, radius, disp_el, sigma, out, plo):
    """The margins of :func:`_credit_margins` into ``out`` and the least per element range into
    ``plo`` (``prange``: threads in ``_margin_parts_par``)."""
    n = credit.shape[0]
    for t in prange(_N_PARTS):
        lo, hi = _part(n, t)
        least = np.inf
        for e in range(lo, hi):
            m = sigma * credit[e] + (sigma - 1.0) * radius[e] - disp_el[e]
            out[e] = m
            least = min(least, m)
        plo[t] = least


#: :func:`_margin_parts` over numba threads.
_margin_parts_par = parallel_twin(_margin_parts, "_margin_parts_par")


@njit(cache=True)
def _credit_margins(credit, radius, disp_el, sigma, out, parallel=False):
    """Each element's skin margin ``sigma c_e + (sigma - 1) r_e - rho_e`` [m] into ``out``; returns the least.

    Invariant of the pair list (``credit`` c_e, from the last build): every pair (i, j) missing
    from it had a gap above ``c_i + c_j`` at the build. With the skin test's map (smallest
    singular value ``sigma``, element residuals ``rho_e = disp_el``) such a pair's gap is now at
    least ``sigma (g0 + r_i + r_j) - r_i - r_j - rho_i - rho_j``, above the sum of the two margins:
    no missing pair can touch while ``2 min_e margin_e > 0``. A full build sets every credit to
    ``skin / 2`` (the test is then the plain skin test); a partial build keeps the margins as
    the credits of the elements it does not search.
    """
    plo = np.empty(_N_PARTS)
    if parallel:
        _margin_parts_par(credit, radius, disp_el, sigma, out, plo)
    else:
        _margin_parts(credit, radius, disp_el, sigma, out, plo)
    return plo.min()
