"""Geometrically exact two-node beam element kernels (Simo–Reissner rod, one-point rule).

Kinematics: every node carries a position ``x`` and a rotation ``q`` (unit quaternion
``(w, x, y, z)``, spatial, identity in the reference configuration). Element e
(nodes a, b; reference length L0; reference frame ``lam0[e]`` whose third column is the
reference tangent) has the relative rotation ``phi = log(R_a^T R_b)``, the midpoint frame
``Lam = R_a exp(phi / 2) lam0`` and the strains (in ``Lam`` coordinates)

    gamma_i = D_i . t  (i = 1, 2),  gamma_3 = |d| / L0 - 1     (shear 1, 2; axial 3)
    kappa = lam0^T phi / L0                  (bending 1, 2; twist 3)

with the chord ``d = x_b - x_a``, its direction ``t = d / |d|`` and the directors ``D_i`` (columns
of ``Lam``): the axial strain is the chord's stretch and the shear the directors' tilt from the
chord (Engesser's choice). To first order these are the Simo–Reissner strains
``Lam^T d / L0 - e3``. Those let a stretched section tilt to shed axial strain: with a linear
law, ``½ EA (λ cos γ - 1)² + ½ κGA (λ sin γ)²`` is least at ``λ cos γ = EA / (EA - κGA)``, so a
not quite straight fibre carried at most ``EA κGA / (EA - κGA)`` (PET: 0.12 EA) and then
collapsed in shear (Haringx's tensile buckling). Here the stretch alone carries the tension.

with the energy ``U = L0 / 2 (gamma . Cg gamma + kappa . Ck kappa)``, ``Cg = (kGA, kGA, EA)``,
``Ck = (EI, EI, GJ)``. The nodal forces and moments are the exact derivatives of U (the
variations of the midpoint frame and of ``phi`` use the SO(3) left Jacobian), so the
explicit integration conserves energy to O(dt^2) and the energy balance is a real check.
Cost: about 450 flops per element and step, O(E). The element arithmetic runs SIMD over
blocks of ``BLOCK`` elements: the end rotations and chords are gathered into a flat scratch
block, :func:`_beam_block` computes the block branch-free (no trigonometric calls: the angle
comes from a half-angle atan series, the SO(3) Jacobian coefficients from the half-angle
quaternion; blocks of small relative rotations use the series alone), and the end forces are
scattered to the nodes (serial) or written per element end and gathered per node through a
node-to-element CSR table (parallel, no atomics). Element constants live in one blocked SoA
table (:func:`element_constants`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# Fast-math flags that only change round-off (reassociation, reciprocal multiplication, signed
# zeros). NaN/inf semantics are kept ('nnan'/'ninf' are NOT set), so the non-finite checks of the
# integrator stay valid. No FMA contraction ('contract'): LLVM contracts a loop's SIMD body and its
# scalar remainder differently, so an element's forces depended on where its block piece ended
# (threads' parts against serial: 1 ulp apart after 300 steps) and on the memory layout (which
# tests failed changed with PYTHONHASHSEED). Without it the same state gives the
# same run bit for bit, threaded or not; it costs about 15 % of the contact-free beam step
# (benchmarks/bench_solver.py, 2026-12-21: 91-97 -> 105-110 ns per element-step serial).
FASTMATH = {"arcp", "nsz", "reassoc"}


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _jl_coeffs(t, c, s, small):
    """alpha1 = (1 - cos t)/t^2, alpha2 = (t - sin t)/t^3 of the SO(3) left Jacobian.

    ``c = cos t``, ``s = sin t`` are given (the half-angle quaternion of the element holds
    them), so no trigonometric calls; 1 - cos t = s^2 / (1 + c) has no cancellation. Below
    t = 0.05 the series (to t^8: truncation < 1e-21) avoids the cancellation in t - sin t;
    ``small`` (a constant: the caller knows t < 0.05) keeps only the series.
    """
    t2 = t * t
    if small or t < 0.05:
        a1 = 0.5 - t2 * (1.0 / 24.0 - t2 * (1.0 / 720.0 - t2 * (1.0 / 40320.0 - t2 * (1.0 / 3628800.0))))
        a2 = 1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5040.0 - t2 * (1.0 / 362880.0 - t2 * (1.0 / 39916800.0))))
        return a1, a2
    return s * s / ((1.0 + c) * t2), (t - s) / (t2 * t)


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _jlinv_beta(th, ch, sh, small):
    """beta = 1/th^2 - (1 + cos th)/(2 th sin th) of the inverse left Jacobian.

    ``ch = cos(th/2)``, ``sh = sin(th/2)`` are given: (1 + cos th)/(2 th sin th) =
    ch / (2 th sh), no trigonometric calls. Below th = 0.1 the series (to th^8: truncation
    < 1e-20) avoids the cancellation; ``small`` (a constant: th < 0.1) keeps only the series.
    """
    t2 = th * th
    if small or th < 0.1:
        return 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 * (1.0 / 1209600.0 + t2 * (1.0 / 47900160.0))))
    return (1.0 / th - 0.5 * ch / sh) / th


#: rows of the element constant table of :func:`element_constants`
EC_ROWS = 17
#: elements per block of the serial kernel (its scratch arrays stay in the L1 cache)
BLOCK = 128


@njit(cache=True)
def element_constants(lam0, cg, ck, L0):
    """Element constants, flat, in blocks of ``BLOCK`` elements: block k holds 17 rows of BLOCK
    values (lam0 row-major (9), Cg (3), Ck (3), L0, 1/L0), so that row i of element e is at
    ``(e // BLOCK) * 17 * BLOCK + i * BLOCK + e % BLOCK`` (padding of the last block: 1.0)."""
    E = L0.shape[0]
    nb = (E + BLOCK - 1) // BLOCK
    C = np.ones(nb * EC_ROWS * BLOCK)
    for e in range(E):
        c = (e // BLOCK) * EC_ROWS * BLOCK + e % BLOCK
        for i in range(3):
            for j in range(3):
                C[c + (3 * i + j) * BLOCK] = lam0[e, i, j]
            C[c + (9 + i) * BLOCK] = cg[e, i]
            C[c + (12 + i) * BLOCK] = ck[e, i]
        C[c + 15 * BLOCK] = L0[e]
        C[c + 16 * BLOCK] = 1.0 / L0[e]
    return C


@njit(cache=True, parallel=True)
def _beam_forces_par(x, q, el, C, fe, me, nloc, mloc, ue):
    """Parallel version of :func:`_beam_forces` (the blocks of elements over threads)."""
    nb = (el.shape[0] + BLOCK - 1) // BLOCK
    nch = min(nb, 64)
    size = (nb + nch - 1) // nch
    for c in prange(nch):
        G = np.empty(11 * BLOCK)
        O = np.empty(16 * BLOCK)
        for k in range(c * size, min(nb, (c + 1) * size)):
            _beam_forces_block(k, x, q, el, C, fe, me, nloc, mloc, ue, G, O)


@njit(cache=True)
def _beam_forces(x, q, el, C, fe, me, nloc, mloc, ue):
    """Element end forces/moments (E, 2, 3), local resultants (E, 3) and energies (E,) (serial)."""
    G = np.empty(11 * BLOCK)
    O = np.empty(16 * BLOCK)
    for k in range((el.shape[0] + BLOCK - 1) // BLOCK):
        _beam_forces_block(k, x, q, el, C, fe, me, nloc, mloc, ue, G, O)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _gather_block(e0, n, x, q, el, G):
    """End rotations and chords of elements e0..e0+n-1 into G (11 rows of BLOCK)."""
    B = BLOCK
    for j in range(n):
        a = el[e0 + j, 0]
        b = el[e0 + j, 1]
        for d in range(4):
            G[d * B + j] = q[a, d]
            G[(4 + d) * B + j] = q[b, d]
        for d in range(3):
            G[(8 + d) * B + j] = x[b, d] - x[a, d]


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _beam_forces_block(k, x, q, el, C, fe, me, nloc, mloc, ue, G, O):
    """Block k of elements into the end arrays fe, me (E, 2, 3) and nloc, mloc, ue."""
    B = BLOCK
    e0 = k * B
    n = min(B, el.shape[0] - e0)
    _gather_block(e0, n, x, q, el, G)
    _beam_block(n, k * EC_ROWS * B, G, C, O)
    for j in range(n):
        e = e0 + j
        for d in range(3):
            fe[e, 0, d] = O[d * B + j]
            fe[e, 1, d] = -O[d * B + j]
            me[e, 0, d] = O[(3 + d) * B + j]
            me[e, 1, d] = O[(6 + d) * B + j]
            nloc[e, d] = O[(9 + d) * B + j]
            mloc[e, d] = O[(12 + d) * B + j]
        ue[e] = O[15 * B + j]


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _beam_block(n, c0, G, C, O):
    """n elements (within one block of C) from the gathered node data G (11 rows of BLOCK) and
    the element constants C[c0:] (17 rows BLOCK apart) into O (16 rows of BLOCK), all flat.

    Three flat arrays, rows a compile-time BLOCK apart: the loops vectorise (SIMD over the
    elements of the block). A block whose relative rotations are all below 0.1 rad (nearly
    always) runs the small-angle version (series only: fewer divisions and square roots).
    """
    B = BLOCK
    large = 0
    for j in range(n):
        rw = G[j] * G[4 * B + j] + G[B + j] * G[5 * B + j] + G[2 * B + j] * G[6 * B + j] + G[3 * B + j] * G[7 * B + j]
        rx = G[j] * G[5 * B + j] - G[4 * B + j] * G[B + j] - (G[2 * B + j] * G[7 * B + j] - G[3 * B + j] * G[6 * B + j])
        ry = G[j] * G[6 * B + j] - G[4 * B + j] * G[2 * B + j] - (G[3 * B + j] * G[5 * B + j] - G[B + j] * G[7 * B + j])
        rz = G[j] * G[7 * B + j] - G[4 * B + j] * G[3 * B + j] - (G[B + j] * G[6 * B + j] - G[2 * B + j] * G[5 * B + j])
        large += 1 if rx * rx + ry * ry + rz * rz > 0.0025 * rw * rw else 0
    if large == 0:
        _block_loop(n, c0, G, C, O, True)
    else:
        _block_loop(n, c0, G, C, O, False)


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _block_loop(n, c0, G, C, O, small):
    """The element loop of :func:`_beam_block` (``small`` a constant at each call)."""
    B = BLOCK
    for j in range(n):
        r = _beam_element(G[j], G[1 * B + j], G[2 * B + j], G[3 * B + j], G[4 * B + j], G[5 * B + j],
                          G[6 * B + j], G[7 * B + j], G[8 * B + j], G[9 * B + j], G[10 * B + j], C[c0 + j],
                          C[c0 + 1 * B + j], C[c0 + 2 * B + j], C[c0 + 3 * B + j], C[c0 + 4 * B + j],
                          C[c0 + 5 * B + j], C[c0 + 6 * B + j], C[c0 + 7 * B + j], C[c0 + 8 * B + j],
                          C[c0 + 9 * B + j], C[c0 + 10 * B + j], C[c0 + 11 * B + j], C[c0 + 12 * B + j],
                          C[c0 + 13 * B + j], C[c0 + 14 * B + j], C[c0 + 15 * B + j], C[c0 + 16 * B + j], small)
        O[j] = r[0]
        O[1 * B + j] = r[1]
        O[2 * B + j] = r[2]
        O[3 * B + j] = r[3]
        O[4 * B + j] = r[4]
        O[5 * B + j] = r[5]
        O[6 * B + j] = r[6]
        O[7 * B + j] = r[7]
        O[8 * B + j] = r[8]
        O[9 * B + j] = r[9]
        O[10 * B + j] = r[10]
        O[11 * B + j] = r[11]
        O[12 * B + j] = r[12]
        O[13 * B + j] = r[13]
        O[14 * B + j] = r[14]
        O[15 * B + j] = r[15]


@njit(cache=True)
def _beam_forces_add(x, q, el, C, nloc, mloc, ue, f, m, G, O):
    """Serial: nodal forces and moments of all elements into f, m (N, 3) (overwritten)."""
    _beam_forces_add_range(0, el.shape[0], 0, f.shape[0], x, q, el, C, nloc, mloc, ue, f, m, G, O)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _beam_forces_add_range(e0, e1, n0, n1, x, q, el, C, nloc, mloc, ue, f, m, G, O):
    """Forces and moments of elements e0..e1-1 into the nodes n0..n1-1 of f, m (overwritten there).

    The elements must touch only those nodes. Pieces of at most ``BLOCK`` elements that do
    not cross a block of C: gather the end rotations and chords into G (11 * BLOCK),
    compute them with the vectorised :func:`_beam_block` into O (16 * BLOCK), then add the
    end forces and moments to the nodes (no per-element end arrays, no node gather pass).
    """
    f[n0:n1] = 0.0
    m[n0:n1] = 0.0
    B = BLOCK
    e = e0
    while e < e1:
        n = min(e1, (e // B + 1) * B) - e
        _gather_block(e, n, x, q, el, G)
        _beam_block(n, (e // B) * EC_ROWS * B + e % B, G, C, O)
        _scatter_block(e, n, el, O, f, m, nloc, mloc, ue)
        e += n


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _scatter_block(e0, n, el, O, f, m, nloc, mloc, ue):
    """Add the end forces/moments of elements e0..e0+n-1 (O, 16 rows of BLOCK) to the nodes.

    Along a chain (node a of an element = node b of the one before) the b-end share is carried
    in registers to the next element instead of a store and reload of the same node.
    """
    B = BLOCK
    pb = -1
    cf0 = cf1 = cf2 = cm0 = cm1 = cm2 = 0.0
    for j in range(n):
        a = el[e0 + j, 0]
        b = el[e0 + j, 1]
        fa0, fa1, fa2 = O[j], O[B + j], O[2 * B + j]
        ma0, ma1, ma2 = O[3 * B + j], O[4 * B + j], O[5 * B + j]
        if a == pb:
            fa0 += cf0
            fa1 += cf1
            fa2 += cf2
            ma0 += cm0
            ma1 += cm1
            ma2 += cm2
        elif pb >= 0:
            f[pb, 0] += cf0
            f[pb, 1] += cf1
            f[pb, 2] += cf2
            m[pb, 0] += cm0
            m[pb, 1] += cm1
            m[pb, 2] += cm2
        f[a, 0] += fa0
        f[a, 1] += fa1
        f[a, 2] += fa2
        m[a, 0] += ma0
        m[a, 1] += ma1
        m[a, 2] += ma2
        cf0, cf1, cf2 = -O[j], -O[B + j], -O[2 * B + j]
        cm0, cm1, cm2 = O[6 * B + j], O[7 * B + j], O[8 * B + j]
        pb = b
        for d in range(3):
            nloc[e0 + j, d] = O[(9 + d) * B + j]
            mloc[e0 + j, d] = O[(12 + d) * B + j]
        ue[e0 + j] = O[15 * B + j]
    if pb >= 0:
        f[pb, 0] += cf0
        f[pb, 1] += cf1
        f[pb, 2] += cf2
        m[pb, 0] += cm0
        m[pb, 1] += cm1
        m[pb, 2] += cm2


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _rotmat9(w, x, y, z):
    """Rotation matrix of the unit quaternion (w, x, y, z) as 9 scalars, row-major."""
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _half_angle_factor(s, rw, small):
    """fac = th / s with th = 2 atan2(s, rw) for s >= 0, rw >= 0 (fac = 2 / rw at s = 0).

    Branch-free, so that the element loop vectorises: three half-angle steps
    tan(a/2) = t / (1 + sqrt(1 + t^2)) take tan(th/4) = s / (1 + rw) down to
    t3 = tan(th/16) <= tan(pi/16), then atan(t3) / t3 by its series to t3^22 (truncation
    below 1e-17; measured relative error <= 7e-16 over 0..pi). No singularity at s = 0:
    th / s = 16 (atan(t3) / t3) / ((1 + rw)(1 + r1)(1 + r2)). ``small`` (a constant: the
    caller knows s <= 0.05 rw) uses the series of atan(z) / z, z = s / rw, to z^16 instead
    (truncation < 1e-24).
    """
    if small:
        ir = 1.0 / rw
        z = s * ir
        z = z * z
        return 2.0 * ir * (1.0 - z * (1.0 / 3.0 - z * (0.2 - z * (1.0 / 7.0 - z * (1.0 / 9.0 - z * (
            1.0 / 11.0 - z * (1.0 / 13.0 - z * (1.0 / 15.0 - z * (1.0 / 17.0)))))))))
    t1 = s / (1.0 + rw)
    r1 = math.sqrt(1.0 + t1 * t1)
    t2 = t1 / (1.0 + r1)
    r2 = math.sqrt(1.0 + t2 * t2)
    t3 = t2 / (1.0 + r2)
    z = t3 * t3
    p = 1.0 - z * (1.0 / 3.0 - z * (0.2 - z * (1.0 / 7.0 - z * (1.0 / 9.0 - z * (1.0 / 11.0 - z * (
        1.0 / 13.0 - z * (1.0 / 15.0 - z * (1.0 / 17.0 - z * (1.0 / 19.0 - z * (1.0 / 21.0 - z * (1.0 / 23.0)))))))))))
    return 16.0 * p / ((1.0 + rw) * (1.0 + r1) * (1.0 + r2))


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _beam_element(aw, ax, ay, az, bw, bx, by, bz, dx, dy, dz, l00, l01, l02, l10, l11, l12, l20, l21, l22,
                  cg0, cg1, cg2, ck0, ck1, ck2, Le, il, small):
    """One element from scalars: end rotations qa, qb, chord d = x_b - x_a, reference frame
    lam0 (row-major), stiffnesses Cg, Ck, L0 and 1 / L0.

    Returns 16 scalars: the force on node a (node b gets its negative), the moment on a, the
    moment on b, the local resultants n and m, and the element energy. Branch-free (the small
    angle series are selects), so a loop over elements vectorises. ``small`` (a constant
    True when the relative rotation is below 0.1 rad: s <= 0.05 rw) keeps only the series.
    """
    # relative rotation qr = conj(qa) * qb (in a's material coordinates)
    rw = aw * bw + ax * bx + ay * by + az * bz
    rx = aw * bx - bw * ax - (ay * bz - az * by)
    ry = aw * by - bw * ay - (az * bx - ax * bz)
    rz = aw * bz - bw * az - (ax * by - ay * bx)
    sg = 1.0 if rw >= 0.0 else -1.0  # the shorter of q and -q
    rw, rx, ry, rz = sg * rw, sg * rx, sg * ry, sg * rz
    s = math.sqrt(rx * rx + ry * ry + rz * rz)
    fac = _half_angle_factor(s, rw, small)
    th = fac * s
    px, py, pz = fac * rx, fac * ry, fac * rz  # phi
    # half rotation sqrt(qr) = normalize(1 + qr), midpoint qm = qa * qh
    hw = 1.0 + rw
    hn = 1.0 / math.sqrt(hw * hw + s * s)
    hw *= hn
    hx, hy, hz = rx * hn, ry * hn, rz * hn
    mw = aw * hw - (ax * hx + ay * hy + az * hz)
    mx = aw * hx + hw * ax + (ay * hz - az * hy)
    my = aw * hy + hw * ay + (az * hx - ax * hz)
    mz = aw * hz + hw * az + (ax * hy - ay * hx)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotmat9(mw, mx, my, mz)
    # directors D0, D1 of Lam = R lam0 (D2 is not needed: the axial strain is the chord's stretch)
    L00 = r00 * l00 + r01 * l10 + r02 * l20
    L01 = r00 * l01 + r01 * l11 + r02 * l21
    L10 = r10 * l00 + r11 * l10 + r12 * l20
    L11 = r10 * l01 + r11 * l11 + r12 * l21
    L20 = r20 * l00 + r21 * l10 + r22 * l20
    L21 = r20 * l01 + r21 * l11 + r22 * l21
    # chord stretch and direction t = d / |d| (Engesser's strains, see the module docstring)
    ln = math.sqrt(dx * dx + dy * dy + dz * dz)
    iln = 1.0 / ln
    tx, ty, tz = dx * iln, dy * iln, dz * iln
    g0 = L00 * tx + L10 * ty + L20 * tz  # tilt of the directors D0, D1 from the chord
    g1 = L01 * tx + L11 * ty + L21 * tz
    g2 = ln * il - 1.0  # chord stretch - 1
    k0 = (l00 * px + l10 * py + l20 * pz) * il
    k1 = (l01 * px + l11 * py + l21 * pz) * il
    k2 = (l02 * px + l12 * py + l22 * pz) * il
    n0 = cg0 * g0
    n1 = cg1 * g1
    n2 = cg2 * g2
    m0 = ck0 * k0
    m1 = ck1 * k1
    m2 = ck2 * k2
    u = 0.5 * Le * (n0 * g0 + n1 * g1 + n2 * g2 + m0 * k0 + m1 * k1 + m2 * k2)
    # spatial force N = dU/dd = n2 t + (L0 / |d|) sum_i n_i (D_i - g_i t)
    sl = Le * iln
    Nx = n2 * tx + sl * (n0 * (L00 - g0 * tx) + n1 * (L01 - g1 * tx))
    Ny = n2 * ty + sl * (n0 * (L10 - g0 * ty) + n1 * (L11 - g1 * ty))
    Nz = n2 * tz + sl * (n0 * (L20 - g0 * tz) + n1 * (L21 - g1 * tz))
    # g: derivative of U wrt the midpoint rotation, L0 sum_i n_i (D_i x t)
    gx = Le * (n0 * (L10 * tz - L20 * ty) + n1 * (L11 * tz - L21 * ty))
    gy = Le * (n0 * (L20 * tx - L00 * tz) + n1 * (L21 * tx - L01 * tz))
    gz = Le * (n0 * (L00 * ty - L10 * tx) + n1 * (L01 * ty - L11 * tx))
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = _rotmat9(aw, ax, ay, az)
    yx = a00 * gx + a10 * gy + a20 * gz
    yy = a01 * gx + a11 * gy + a21 * gz
    yz = a02 * gx + a12 * gy + a22 * gz
    # y1 = J_l(phi/2)^T y = y - a1 (h x y) + a2 h x (h x y), h = phi / 2
    c1, c2 = _jl_coeffs(0.5 * th, rw, s, small)  # (rw, s) = (cos, sin) of th / 2
    hx2, hy2, hz2 = 0.5 * px, 0.5 * py, 0.5 * pz
    cx = hy2 * yz - hz2 * yy
    cy = hz2 * yx - hx2 * yz
    cz = hx2 * yy - hy2 * yx
    ccx = hy2 * cz - hz2 * cy
    ccy = hz2 * cx - hx2 * cz
    ccz = hx2 * cy - hy2 * cx
    y1x = yx - c1 * cx + c2 * ccx
    y1y = yy - c1 * cy + c2 * ccy
    y1z = yz - c1 * cz + c2 * ccz
    # the bending part z = lam0 mloc also needs J_l^{-T}(phi); then rotate by R_a
    beta = _jlinv_beta(th, rw, s, small)
    zx = l00 * m0 + l01 * m1 + l02 * m2
    zy = l10 * m0 + l11 * m1 + l12 * m2
    zz = l20 * m0 + l21 * m1 + l22 * m2
    # part 0: A^T g = 0.5 * R_a J^{-T} J_h^T R_a^T g
    cx = py * y1z - pz * y1y
    cy = pz * y1x - px * y1z
    cz = px * y1y - py * y1x
    ccx = py * cz - pz * cy
    ccy = pz * cx - px * cz
    ccz = px * cy - py * cx
    vx = y1x + 0.5 * cx + beta * ccx
    vy = y1y + 0.5 * cy + beta * ccy
    vz = y1z + 0.5 * cz + beta * ccz
    atx = 0.5 * (a00 * vx + a01 * vy + a02 * vz)
    aty = 0.5 * (a10 * vx + a11 * vy + a12 * vz)
    atz = 0.5 * (a20 * vx + a21 * vy + a22 * vz)
    # part 1: R_a J^{-T}(phi) z
    cx = py * zz - pz * zy
    cy = pz * zx - px * zz
    cz = px * zy - py * zx
    ccx = py * cz - pz * cy
    ccy = pz * cx - px * cz
    ccz = px * cy - py * cx
    vx = zx + 0.5 * cx + beta * ccx
    vy = zy + 0.5 * cy + beta * ccy
    vz = zz + 0.5 * cz + beta * ccz
    sx = a00 * vx + a01 * vy + a02 * vz
    sy = a10 * vx + a11 * vy + a12 * vz
    sz = a20 * vx + a21 * vy + a22 * vz
    return (Nx, Ny, Nz, atx - gx + sx, aty - gy + sy, atz - gz + sz, -atx - sx, -aty - sy, -atz - sz,
            n0, n1, n2, m0, m1, m2, u)


@njit(cache=True, parallel=True)
def _gather_par(ptr, idx, fe, me, f, m):
    """Parallel version of :func:`_gather`."""
    n = f.shape[0]
    nch = 64
    size = (n + nch - 1) // nch
    for c in prange(nch):
        i0 = c * size
        i1 = min(n, i0 + size)
        if i0 < i1:
            _gather_range(i0, i1, ptr, idx, fe, me, f, m)


@njit(cache=True)
def _gather(ptr, idx, fe, me, f, m):
    """f[i] = sum of the element end forces at node i (CSR ptr/idx of e*2+end); same for m."""
    _gather_range(0, f.shape[0], ptr, idx, fe, me, f, m)


@njit(cache=True)
def _gather_range(i0, i1, ptr, idx, fe, me, f, m):
    fe2 = fe.reshape(-1, 3)
    me2 = me.reshape(-1, 3)
    for i in range(i0, i1):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        mx = 0.0
        my = 0.0
        mz = 0.0
        for k in range(ptr[i], ptr[i + 1]):
            j = idx[k]
            fx += fe2[j, 0]
            fy += fe2[j, 1]
            fz += fe2[j, 2]
            mx += me2[j, 0]
            my += me2[j, 1]
            mz += me2[j, 2]
        f[i, 0] = fx
        f[i, 1] = fy
        f[i, 2] = fz
        m[i, 0] = mx
        m[i, 1] = my
        m[i, 2] = mz


@njit(cache=True)
def _stable_dt(L0, area, inertia, rho, E, G, kshear, ms, rs, n_axial, out):
    """Element-by-element bound of the stable central-difference step (E,) [s].

    Uses the element's own lumped mass share (m = ms rho A L0 / 2 per node, rotary
    j = rs ms rho 2I L0 / 2) and the exact frequencies of the linear one-point element:
    axial 4E/(ms rho L0^2), torsion and antisymmetric bending 2k/j, coupled
    shear-rotation kGA L0 (2/(L0^2 m) + 1/(2 j)) plus the geometric stiffness of the
    current axial force. The global maximum frequency never exceeds the largest element
    one, so dt = 2 / omega_max is safe (times the user's safety factor).
    """
    for e in range(L0.shape[0]):
        L = L0[e]
        A = area[e]
        I = inertia[e]
        m = ms[e] * rho * A * L * 0.5
        j = rs * ms[e] * rho * I * L
        w_ax = 2.0 * E * A / (L * m)
        w_tor = 2.0 * G * 2.0 * I / (L * j)
        w_bend = 2.0 * E * I / (L * j)
        w_sh = kshear * G * A * L * (2.0 / (L * L * m) + 0.5 / j) + 2.0 * abs(n_axial[e]) / (L * m)
        w2 = max(max(w_ax, w_tor), max(w_bend, w_sh))
        out[e] = 2.0 / math.sqrt(w2)


@njit(cache=True)
def _element_stress(nloc, mloc, radius, out_sigma1):
    """Maximum principal stress at the fibre surface, sigma = N/A + |M| r / I, tau = |T| r / J."""
    for e in range(nloc.shape[0]):
        r = radius[e]
        A = math.pi * r * r
        I = 0.25 * math.pi * r**4
        J = 2.0 * I
        M = math.sqrt(mloc[e, 0] ** 2 + mloc[e, 1] ** 2)
        sig = nloc[e, 2] / A + M * r / I
        tau = abs(mloc[e, 2]) * r / J
        out_sigma1[e] = 0.5 * sig + math.sqrt(0.25 * sig * sig + tau * tau)
