"""Contact kernels and the BeamContact provider under prescribed motions (no integrator needed)."""

from types import SimpleNamespace

import numpy as np
import pytest

from ct2fibre._shared.errors import InputError
from solver._kernels import contact as K
from solver.contact import BeamContact, system_arrays

R = 5e-6  # fibre radius [m]


def make_system(x0, elements, radius=R, fibre=None, E1=7.02e9):
    return SimpleNamespace(x0=np.asarray(x0, float), elements=np.asarray(elements, np.int64), radius_m=radius,
                           element_fibre=fibre, material=SimpleNamespace(E1_Pa=E1))


def chain(p0, p1, n_el):
    s = np.linspace(0, 1, n_el + 1)[:, None]
    return np.asarray(p0, float) + s * (np.asarray(p1, float) - np.asarray(p0, float))


def chains(polylines):
    xs, els, off = [], [], 0
    for pts in polylines:
        n = len(pts)
        xs.append(pts)
        els.append(np.c_[np.arange(n - 1), np.arange(1, n)] + off)
        off += n
    return np.vstack(xs), np.vstack(els)


# ---------------------------------------------------------------- narrow phase
def _brute_closest(p0, p1, q0, q1, n=801):
    s = np.linspace(0, 1, n)
    P = p0 + s[:, None] * (p1 - p0)
    Q = q0 + s[:, None] * (q1 - q0)
    d = np.linalg.norm(P[:, None, :] - Q[None, :, :], axis=2)
    return d.min()


def test_closest_points_match_dense_sampling():
    rng = np.random.default_rng(1)
    for _ in range(40):
        p0, p1, q0, q1 = rng.normal(size=(4, 3))
        s, t = K._closest_params(*p0, *p1, *q0, *q1)
        d = np.linalg.norm(p0 + s * (p1 - p0) - q0 - t * (q1 - q0))
        assert 0 <= s <= 1 and 0 <= t <= 1
        ref = _brute_closest(p0, p1, q0, q1)
        assert d <= ref + 1e-12
        assert d >= ref - 5e-3  # sampling resolution


def test_closest_points_parallel_and_crossing():
    # parallel, overlapping over x in [0.5, 1]: middle of the overlap
    s, t = K._closest_params(0, 0, 0, 1, 0, 0, 0.5, 1, 0, 1.5, 1, 0)
    assert s == pytest.approx(0.75) and t == pytest.approx(0.25)
    # exactly crossing (distance 0) and perpendicular
    s, t = K._closest_params(-1, 0, 0, 1, 0, 0, 0, -1, 0, 0, 1, 0)
    assert (s, t) == (pytest.approx(0.5), pytest.approx(0.5))
    # degenerate segment (a point)
    s, t = K._closest_params(0, 0, 0, 0, 0, 0, -1, 1, 0, 1, 1, 0)
    assert t == pytest.approx(0.5)


# ---------------------------------------------------------------- broad phase
def random_bundle(n_fibres, n_el, seed=0, length=200e-6, spread=30e-6):
    rng = np.random.default_rng(seed)
    lines = []
    for _ in range(n_fibres):
        c = rng.uniform(-spread, spread, 2)
        d = rng.normal(size=3) * [0.3, 0.3, 1.0]
        d /= np.linalg.norm(d)
        mid = np.r_[c, 0.0]
        pts = chain(mid - d * length / 2, mid + d * length / 2, n_el)
        pts += rng.normal(scale=1e-6, size=pts.shape)
        lines.append(pts)
    return chains(lines)


@pytest.mark.parametrize("skin", [0.0, 2e-6, 10e-6])
def test_broad_phase_matches_brute_force(skin):
    x, el = random_bundle(12, 15, seed=3)
    a = system_arrays(make_system(x, el))
    args = (x, a["elements"], a["radius"], skin, a["fibre"], a["s_lo"], a["s_hi"], 2.0)
    got = K._build_pairs(*args)
    ref = K._brute_force_pairs(*args)
    assert len(ref) > 50
    assert np.array_equal(got, ref)  # same pairs, same (lexicographic) order


def test_broad_phase_with_a_skin_per_element_lists_the_pairs_within_half_their_two_skins():
    """Per-element skins s_e: each pair whose surfaces are at most (s_i + s_j) / 2 apart, no
    other, in the same order with either build (serial, chunked over threads) and the hot search."""
    x, el = random_bundle(12, 15, seed=3)
    a = system_arrays(make_system(x, el))
    rng = np.random.default_rng(8)
    skin = np.where(rng.random(len(el)) < 0.1, 20e-6, 2e-6)  # a few elements with a large skin
    args = (x, a["elements"], a["radius"], skin, a["fibre"], a["s_lo"], a["s_hi"], 2.0)
    got = K._build_pairs_gaps(*args)
    cand = K._brute_force_pairs(x, a["elements"], a["radius"], float(skin.max()), a["fibre"], a["s_lo"],
                                a["s_hi"], 2.0)
    s_, t_, d = (np.empty(len(cand)) for _ in range(3))
    K._segment_distances(x, a["elements"], cand, s_, t_, d)
    i, j = cand[:, 0], cand[:, 1]
    ref = cand[d - a["radius"][i] - a["radius"][j] <= 0.5 * (skin[i] + skin[j])]
    assert np.array_equal(got[0], ref) and len(ref) > 50
    uniform = K._build_pairs(x, a["elements"], a["radius"], 2e-6, a["fibre"], a["s_lo"], a["s_hi"], 2.0)
    assert len(ref) > len(uniform)  # the large skins list more
    _same_list(K._build_pairs_gaps(*args, 2, 5, True, 12, 2), got)
    hot = rng.random(len(el)) < 0.2
    sel = hot[got[0][:, 0]] | hot[got[0][:, 1]]
    for par, n_chunks in ((False, 1), (False, 7), (True, 7)):
        _same_list(K._hot_pairs_gaps(*args, hot.copy(), par, 2, 0.005, n_chunks, 2), (got[0][sel], got[1][sel]))


def test_broad_phase_never_misses_a_contact_within_half_skin():
    x, el = random_bundle(10, 12, seed=5)
    a = system_arrays(make_system(x, el))
    skin = 4e-6
    pairs = K._build_pairs(x, a["elements"], a["radius"], skin, a["fibre"], a["s_lo"], a["s_hi"], 2.0)
    rng = np.random.default_rng(0)
    dx = rng.normal(size=x.shape)
    dx *= (0.49 * skin) / np.linalg.norm(dx, axis=1, keepdims=True)
    y = x + dx
    allp = K._brute_force_pairs(y, a["elements"], a["radius"], 0.0, a["fibre"], a["s_lo"], a["s_hi"], 2.0)
    s, t, d = (np.empty(len(allp)) for _ in range(3))
    K._segment_distances(y, a["elements"], allp, s, t, d)
    touching = allp[d < 2 * R]
    keys = set(map(tuple, pairs))
    assert len(touching) > 10
    assert all(tuple(p) in keys for p in touching)


def test_exclusions_and_self_contact():
    # a hairpin: one fibre folded back on itself at 1.8 radii spacing -> its two legs touch
    n = 20
    leg = chain((0, 0, 0), (100e-6, 0, 0), n)
    back = chain((100e-6, 1.8 * R, 0), (0, 1.8 * R, 0), n)
    x = np.vstack([leg, back])
    el = np.c_[np.arange(2 * n + 1), np.arange(1, 2 * n + 2)]
    a = system_arrays(make_system(x, el))
    assert np.all(a["fibre"] == 0)
    pairs = K._build_pairs(x, a["elements"], a["radius"], 1e-6, a["fibre"], a["s_lo"], a["s_hi"], 2.0)
    # no pair of elements sharing a node, none closer than 4 radii along the fibre
    arc = np.maximum(a["s_lo"][pairs[:, 0]], a["s_lo"][pairs[:, 1]]) - np.minimum(
        a["s_hi"][pairs[:, 0]], a["s_hi"][pairs[:, 1]])
    assert np.all(arc >= 4 * R)
    # but the far legs do contact: element 0 (start of the first leg) pairs with the last element
    assert (0, 2 * n) in set(map(tuple, pairs))


# ---------------------------------------------------------------- forces
def crossing_pair(n_el=2, z=2 * R):
    """Fibre A along x at z=0, fibre B along y at height z (crossing above A's middle node)."""
    a = chain((-20e-6, 0, 0), (20e-6, 0, 0), n_el)
    b = chain((0, -20e-6, z), (0, 20e-6, z), 3)  # odd: B's middle is inside an element
    return chains([a, b])


def run_prescribed(c, x_of_t, t_end, n_steps, m_nodes=None):
    """Drive positions x(t); return arrays of time, forces and the work done against contact."""
    x = x_of_t(0.0)
    n = x.shape[0]
    dt = t_end / n_steps
    work = 0.0
    hist = []
    f_prev = np.zeros((n, 3))
    for k in range(1, n_steps + 1):
        xn = x_of_t(k * dt)
        v = (xn - x) / dt
        f = np.zeros((n, 3))
        c.add_forces(k * dt, dt, xn, v, f, np.zeros((n, 3)))
        work -= float(np.sum(0.5 * (f + f_prev) * (xn - x)))  # trapezoid rule
        hist.append(f)
        x, f_prev = xn, f
    return np.array(hist), work


def test_normal_penalty_force_and_no_double_count():
    x0, el = crossing_pair(n_el=2, z=2 * R + 1e-6)  # A's middle node right under B
    sys = make_system(x0, el)
    c = BeamContact(friction=0.0, damping_ratio=0.0)
    c.prepare(sys, np.full(len(x0), 1e-9))
    assert c.initial_overclosures["count"] == 0
    delta = 0.5e-6
    b_nodes = slice(3, 7)

    def x_of_t(t):
        x = x0.copy()
        x[b_nodes, 2] -= min(t, 1.0) * (1e-6 + delta)
        return x

    f, work = run_prescribed(c, x_of_t, 1.0, 200)
    fz_b = f[-1][b_nodes, 2].sum()
    # A's middle node is shared by two elements: one contact, not two
    assert fz_b == pytest.approx(c.stiffness_N_m * delta, rel=1e-9)
    assert np.allclose(f[-1].sum(axis=0), 0.0, atol=1e-12 * fz_b)
    assert c.n_active == 1
    e = c.energies()
    assert e["contact_elastic_J"] == pytest.approx(0.5 * c.stiffness_N_m * delta**2, rel=1e-9)
    assert sum(e.values()) == pytest.approx(work, rel=1e-2)


def test_default_stiffness_and_stable_dt():
    x0, el = crossing_pair()
    c = BeamContact()
    m = np.full(len(x0), 2e-9)
    c.prepare(make_system(x0, el), m)
    L = np.median(np.linalg.norm(x0[el[:, 1]] - x0[el[:, 0]], axis=1))
    assert c.stiffness_N_m == pytest.approx(0.25 * 7.02e9 * np.pi * R**2 / L)
    assert c.stable_dt() == pytest.approx(np.sqrt(2e-9 / c.stiffness_N_m))
    c100 = BeamContact(penalty_scale=100)
    c100.prepare(make_system(x0, el), m)
    assert c100.stable_dt() == pytest.approx(c.stable_dt() / 10)


@pytest.mark.parametrize("zeta", [0.0, 0.1, 0.3, 0.6, 1.0])
def test_damped_step_factor_is_the_leapfrog_limit_of_a_damped_spring(zeta):
    """The damped factor follows the stability limit of the integrator's leap-frog (damping on the
    lagged half-step velocity), normalised to the calibrated ratio 0.3 and never above 1; the
    contact's stable step carries it. (A rigid wall's step, half the undamped limit of its one
    spring per node, stays stable up to damping 1 at dt_safety 0.8: 0.8 < 2 (sqrt(2) - 1).)"""
    from solver.contact import DAMPING_CALIBRATED, damped_step_factor

    def limit(z):  # largest dt * omega / 2 with spectral radius <= 1, by bisection
        def stable(dt):
            a = np.array([[1 - dt * dt, dt * (1 - 2 * z * dt)], [-dt, 1 - 2 * z * dt]])  # (x_n, v_n-1/2)
            return max(abs(np.linalg.eigvals(a))) <= 1 + 1e-12
        lo, hi = 0.1, 2.0
        for _ in range(60):
            lo, hi = ((lo + hi) / 2, hi) if stable((lo + hi) / 2) else (lo, (lo + hi) / 2)
        return lo

    expect = min(1.0, limit(zeta) / limit(DAMPING_CALIBRATED))
    assert damped_step_factor(zeta) == pytest.approx(expect, rel=1e-6)
    x0, el = crossing_pair()
    m = np.full(len(x0), 2e-9)
    c0, c = BeamContact(damping_ratio=0.0), BeamContact(damping_ratio=zeta)
    for p in (c0, c):
        p.prepare(make_system(x0, el), m)
    assert c.stable_dt() == pytest.approx(damped_step_factor(zeta) * c0.stable_dt(), rel=1e-12)
    assert 0.8 < 2 * limit(1.0)  # (the walls' margin, above)


@pytest.mark.parametrize("mu", [0.1, 0.5])
def test_friction_stick_then_slip_and_dissipation(mu):
    x0, el = crossing_pair(n_el=3)  # A's middle inside an element
    sys = make_system(x0, el)
    c = BeamContact(friction=mu, damping_ratio=0.0, skin_m=1e-6)  # small skin: rebuilds while sliding
    c.prepare(sys, np.full(len(x0), 1e-9))
    delta = 0.4e-6
    b = slice(4, 8)
    T1, T2 = 1.0, 3.0
    slide = 6e-6  # along x (A's axis): B slides along A

    def x_of_t(t):
        x = x0.copy()
        x[b, 2] -= delta * min(t / T1, 1.0)
        x[b, 0] += slide * max(0.0, (t - T1) / (T2 - T1))
        return x

    f, work = run_prescribed(c, x_of_t, T2, 6000)
    k, kt = c.stiffness_N_m, c.tangential_stiffness_N_m
    N = k * delta
    fx = f[:, b, 0].sum(axis=1)
    ns = 2000  # steps of the press phase
    # stick: elastic spring while kt * u < mu N
    u_stick = 0.5 * mu * N / kt
    k_half = ns + int(round(u_stick / slide * (T2 - T1) / T2 * 6000))
    u = slide * ((k_half + 1) * T2 / 6000 - T1) / (T2 - T1)
    assert -fx[k_half] == pytest.approx(kt * u, rel=2e-2)
    # slip: capped at mu N
    assert -fx[-1] == pytest.approx(mu * N, rel=1e-9)
    assert c.n_rebuilds > 3
    e = c.energies()
    slip_dist = slide - mu * N / kt
    assert e["friction_dissipated_J"] == pytest.approx(mu * N * slip_dist, rel=2e-2)
    assert sum(e.values()) == pytest.approx(work, rel=1e-3)


def test_static_friction_above_kinetic():
    x0, el = crossing_pair(n_el=3)
    c = BeamContact(friction=0.2, friction_static=0.4, damping_ratio=0.0)
    c.prepare(make_system(x0, el), np.full(len(x0), 1e-9))
    b = slice(4, 8)
    delta = 0.4e-6

    def x_of_t(t):
        x = x0.copy()
        x[b, 2] -= delta * min(t, 1.0)
        x[b, 0] += 5e-6 * max(0.0, t - 1.0)
        return x

    f, _ = run_prescribed(c, x_of_t, 2.0, 4000)
    N = c.stiffness_N_m * delta
    fx = -f[:, b, 0].sum(axis=1)
    assert fx.max() == pytest.approx(0.4 * N, rel=1e-2)
    assert fx[-1] == pytest.approx(0.2 * N, rel=1e-9)


def test_parallel_fibres_line_contact_is_spread_evenly():
    n = 10
    a = chain((0, 0, 0), (100e-6, 0, 0), n)
    b = chain((0, 0, 2 * R - 0.2e-6), (100e-6, 0, 2 * R - 0.2e-6), n)
    x0, el = chains([a, b])
    c = BeamContact(friction=0.3, overclosure="report", damping_ratio=0.0)
    c.prepare(make_system(x0, el), np.full(len(x0), 1e-9))
    assert c.initial_overclosures["count"] == n  # aligned segments overlap pairwise
    assert c.initial_overclosures["max_depth_m"] == pytest.approx(0.2e-6)
    f = np.zeros_like(x0)
    c.add_forces(0.0, 1e-9, x0, np.zeros_like(x0), f, np.zeros_like(x0))
    fz = f[n + 1:, 2]
    kd = c.stiffness_N_m * 0.2e-6
    assert fz.sum() == pytest.approx(n * kd, rel=1e-9)  # one contact per aligned segment pair
    assert np.allclose(fz[1:-1], kd) and np.allclose(fz[[0, -1]], kd / 2)
    out = c.outputs()
    assert out["contact_count"] == n
    assert out["fibre_nodes_in_contact"].tolist() == [n + 1, n + 1]
    assert out["fibre_mean_normal_force_N"][1] == pytest.approx(n * kd / (n + 1))


@pytest.mark.parametrize("mode", ["report", "keep", "ramp"])
def test_initial_overclosure_modes(mode, caplog):
    x0, el = crossing_pair(n_el=3, z=2 * R - 0.3e-6)
    kw = {"overclosure_ramp_s": 1.0} if mode == "ramp" else {}
    c = BeamContact(friction=0.3, overclosure=mode, damping_ratio=0.0, **kw)
    c.prepare(make_system(x0, el), np.full(len(x0), 1e-9))
    assert "overclosure" in caplog.text
    assert c.initial_overclosures["count"] == 1
    f, work = run_prescribed(c, lambda t: x0.copy(), 2.0, 400)
    fz = f[:, 4:8, 2].sum(axis=1)
    full = c.stiffness_N_m * 0.3e-6
    if mode == "report":
        assert fz[0] == pytest.approx(full)
    elif mode == "keep":
        assert np.all(fz == 0)
    else:
        assert fz[0] < 1e-4 * full and fz[-1] == pytest.approx(full)
        assert np.all(np.diff(fz) >= -1e-15)
        e = c.energies()
        # nothing moved: the energy the ramp put in is exactly what is stored now
        assert e["contact_elastic_J"] == pytest.approx(-e["contact_overclosure_J"], rel=1e-2)
        assert sum(e.values()) == pytest.approx(work, abs=1e-3 * e["contact_elastic_J"])


def test_state_round_trip_reproduces_forces():
    x0, el = crossing_pair(n_el=3)
    b = slice(4, 8)

    def x_of_t(t):
        x = x0.copy()
        x[b, 2] -= 0.4e-6 * min(t, 1.0)
        x[b, 0] += 1e-6 * max(0.0, t - 1.0)
        return x

    c1 = BeamContact(friction=0.3)
    c1.prepare(make_system(x0, el), np.full(len(x0), 1e-9))
    run_prescribed(c1, x_of_t, 1.2, 240)
    state = c1.get_state()
    c2 = BeamContact(friction=0.3)
    c2.prepare(make_system(x0, el), np.full(len(x0), 1e-9))
    c2.set_state(state)
    for c in (c1, c2):
        f = np.zeros_like(x0)
        c.add_forces(1.205, 0.005, x_of_t(1.205), (x_of_t(1.205) - x_of_t(1.2)) / 0.005, f, f.copy())
        c.f_last = f
    assert np.array_equal(c1.f_last, c2.f_last)
    assert c1.energies() == c2.energies()


def test_no_adhesion_with_damping():
    x0, el = crossing_pair(n_el=3, z=2 * R - 0.1e-6)
    c = BeamContact(friction=0.0, damping_ratio=1.0)
    c.prepare(make_system(x0, el), np.full(len(x0), 1e-9))
    v = np.zeros_like(x0)
    v[4:8, 2] = 10.0  # separating fast
    f = np.zeros_like(x0)
    c.add_forces(0.0, 1e-9, x0, v, f, f.copy())
    assert np.all(f == 0)


def test_bad_inputs():
    with pytest.raises(InputError, match="friction"):
        BeamContact(friction=-0.1)
    with pytest.raises(InputError, match="overclosure"):
        BeamContact(overclosure="fix")
    with pytest.raises(InputError, match="overclosure_ramp_s"):
        BeamContact(overclosure="ramp")
    with pytest.raises(InputError, match="friction_static"):
        BeamContact(friction=0.3, friction_static=0.2)
    with pytest.raises(InputError, match="penalty_scale"):
        BeamContact(penalty_scale=0)
    c = BeamContact()
    x0, el = crossing_pair()
    with pytest.raises(InputError, match="node_mass_kg"):
        c.prepare(make_system(x0, el), np.ones(3))
    with pytest.raises(InputError, match="E1_Pa"):
        c.prepare(SimpleNamespace(x0=x0, elements=el, radius_m=R, element_fibre=None, material=None),
                  np.ones(len(x0)))
    with pytest.raises(InputError, match="elements"):
        c.prepare(make_system(x0, np.array([[0, 99]])), np.ones(len(x0)))


# ---------------------------------------------------------------- per-step skip of pairs apart
def test_gap_bounds_are_lower_bounds_and_skipping_changes_nothing():
    """The gap at the build, moved by the skin test's map (sigma) and minus the node residuals,
    bounds the gap now; the kernel skipping pairs by it gives the same forces, energies and
    history bit for bit."""
    rng = np.random.default_rng(7)
    lines = [chain((0, 0, 0), (0, 0, 30 * R), 10), chain((2.1 * R, 0, 0), (2.1 * R, 0, 30 * R), 10),
             chain((0, 2.3 * R, 0), (0, 2.0 * R, 30 * R), 10), chain((-3 * R, -3 * R, 15 * R), (3 * R, 3 * R, 16 * R), 6)]
    x0, el = chains(lines)
    a = system_arrays(make_system(x0, el))
    skin = 1.5 * R
    pairs = K._build_pairs(x0, a["elements"], a["radius"], skin, a["fibre"], a["s_lo"], a["s_hi"], 2.0)
    g_ref = np.zeros(len(pairs))
    K._pair_gaps(x0, a["elements"], a["radius"], pairs, g_ref)
    n_p, n = len(pairs), len(x0)
    for trial in range(20):
        shift = rng.normal(size=3) * 5 * R  # a large common translation plus small relative motion
        x = x0 + shift + rng.normal(size=x0.shape) * 0.15 * R * (trial / 20)
        v = rng.normal(size=x0.shape) * 1e-3
        if trial % 3 == 2:  # an affine part too (stretch with contraction, shear)
            x = x0 + (x0 - x0.mean(0)) @ (np.diag([-0.05, -0.05, 0.1]) + rng.normal(size=(3, 3)) * 0.01).T + (x - x0)
        disp_el = np.zeros(len(el))
        xc = x0.mean(0)
        d0 = x0 - xc
        bound, sigma = K._affine_skin_test(x, x0, xc, np.linalg.pinv(d0.T @ d0), skin, 2 * R, 2 * R, a["elements"],
                                           np.zeros(n), disp_el, np.zeros((6, 3)))
        u = x - x0
        assert bound + 2 * disp_el.max() <= skin * (1 + 1e-12)  # the budget: at most the skin
        assert disp_el.max() <= np.sqrt(np.max(np.sum(u * u, axis=1))) + 1e-18  # never worse than F = I, c = 0
        if trial % 3 == 2:
            assert sigma < 1.0  # the affine map was kept
        gap = np.zeros(n_p)
        K._pair_gaps(x, a["elements"], a["radius"], pairs, gap)
        rr = 2 * R
        lb = sigma * (g_ref + rr) - rr - disp_el[pairs[:, 0]] - disp_el[pairs[:, 1]]
        assert np.all(gap >= lb - 1e-18)
        res = []
        ut = np.tile(rng.normal(size=3) * 1e-9, (n_p, 1)) if trial % 2 else np.zeros((n_p, 3))
        for bounds in (False, True):
            st = dict(ut=ut.copy(), slip=np.zeros(n_p, bool), off=np.zeros(n_p), p_fn=np.zeros(n_p),
                      p_ft=np.zeros((n_p, 3)), p_n=np.zeros((n_p, 3)), p_s=np.zeros(n_p), p_t=np.zeros(n_p),
                      p_gap=np.full(n_p, np.nan), p_fd=np.zeros(n_p))
            args = (x, v, a["elements"], a["radius"], np.full(n, 1e-9), pairs, np.zeros(1, np.int64),
                    np.zeros(0, np.int64), np.zeros(n_p, np.int64), np.zeros(n_p, np.int64), np.zeros(0, np.uint8),
                    np.zeros(0), False, a["drop_end"], a["nbr_node"], st["ut"], st["slip"], st["off"],
                    1.0, 1.0, 1e3, 5e2, 0.1, 0.3, 0.3, 1e-8, st["p_fn"], st["p_ft"], st["p_n"], st["p_s"], st["p_t"],
                    st["p_gap"], st["p_fd"])
            live = np.zeros(n_p, np.uint8)
            K._live_flags(st["ut"], st["slip"], st["p_fn"], st["p_fd"], st["p_ft"], live)
            e = (K._pair_forces(*args, g_ref, disp_el, sigma, np.empty((6, n_p)), np.empty((2, 1)), 0.0, live) if bounds
                 else K._pair_forces(*args, np.full(n_p, -np.inf), np.zeros(len(el)), 1.0, np.empty((6, n_p)),
                                     np.empty((2, 1)), 0.0, live))
            res.append((e, st))
        (e0, s0), (e1, s1) = res
        assert e0 == e1
        for key in ("ut", "slip", "p_fn", "p_ft", "p_fd"):
            assert np.array_equal(s0[key], s1[key]), key
        act = s0["p_fn"] > 0
        assert np.array_equal(s0["p_n"][act], s1["p_n"][act]) and np.array_equal(s0["p_gap"][act], s1["p_gap"][act])
        skipped = np.isfinite(s1["p_gap"]) & (s1["p_gap"] != s0["p_gap"])
        assert np.all(s1["p_gap"][skipped] <= s0["p_gap"][skipped] + 1e-18)  # a lower bound (round-off)
        assert np.all(s0["p_gap"][skipped] > 0)
        if trial == 0:
            assert skipped.sum() > 0  # the test exercises the skip


# ---------------------------------------------------------------- relative (affine) skin test
def _bundle_contact(x0, el, skin, adaptive=True):
    c = BeamContact(friction=0.3, skin_m=skin, pairing="groups", adaptive_skin=adaptive)
    c.prepare(make_system(x0, el), np.full(len(x0), 1e-9))
    return c


def test_uniform_stretch_needs_no_rebuild_until_the_bound_requires_it():
    """A yarn-like bundle stretched along z by up to 30 % with lateral contraction: the affine
    skin test keeps the build's list as long as sigma skin - (1 - sigma) R_hi > 0 (sigma = the
    lateral stretch 1 - 1.5 eps), where the translation test rebuilt after skin / 2 of travel."""
    x0, el = random_bundle(8, 20, seed=2, length=300e-6, spread=12e-6)
    skin = 4e-6
    c = _bundle_contact(x0, el, skin)
    assert c.n_rebuilds == 1
    f = np.zeros_like(x0)
    v = np.zeros_like(x0)
    r_hi = 2 * R
    for eps in np.linspace(0.0, 0.3, 61)[1:]:
        lat = 1.0 - 1.5 * eps  # a strong lateral contraction, to reach the bound
        x = x0 * np.array([lat, lat, 1.0 + eps]) + np.array([1e-6, -2e-6, 0.5 * eps * 300e-6])
        c.add_forces(0.0, 1e-9, x, v, f, v)
        must = lat * skin - (1.0 - lat) * r_hi <= 0.0  # the bound, exact for this map
        assert c.n_rebuilds == (2 if must else 1), (eps, c.n_rebuilds)
        if must:
            break
    assert must  # the loop reached the point where the bound requires a rebuild
    assert eps > 0.15  # a translation-only test rebuilds after 2 um of end travel (eps ~ 1 %)


def _all_touching(x, a):
    allp = K._brute_force_pairs(x, a["elements"], a["radius"], 0.0, a["fibre"], a["s_lo"], a["s_hi"], 2.0)
    s, t, d = (np.empty(len(allp)) for _ in range(3))
    K._segment_distances(x, a["elements"], allp, s, t, d)
    return allp[d - a["radius"][allp[:, 0]] - a["radius"][allp[:, 1]] < 0]


def test_pair_list_without_rebuild_holds_every_contact():
    """Random affine motions (stretch, shear, rotation, contraction) plus random node jitter,
    stepped without the integrator: while the skin test keeps the list, every pair a fresh
    brute-force search finds in contact is in it (also the many contacts formed since the
    build), and every kept pair's skip bound is a lower bound of its gap."""
    kept = new_contacts = 0
    for seed in range(8):
        rng = np.random.default_rng(seed)
        x0, el = random_bundle(10, 12, seed=seed, length=150e-6, spread=14e-6)
        skin = 3e-6
        c = _bundle_contact(x0, el, skin)
        a = system_arrays(make_system(x0, el))
        grad = rng.normal(size=(3, 3)) * 0.1
        jit = rng.uniform(0.2, 1.0) * skin
        f = np.zeros_like(x0)
        v = np.zeros_like(x0)
        for step in range(1, 31):
            w = step / 30
            x = (x0 @ (np.eye(3) + w * grad).T + w * rng.normal(size=3) * 20e-6
                 + rng.normal(size=x0.shape) * jit * w / 3)
            n_rb = c.n_rebuilds
            ref = np.array(c._x_ref)
            c.add_forces(0.0, 1e-9, x, v, f, v)
            if c.n_rebuilds != n_rb:
                continue
            kept += 1
            keys = set(map(tuple, c.pairs))
            touching = _all_touching(x, a)
            assert all(tuple(p) in keys for p in touching), (seed, step)
            before = set(map(tuple, _all_touching(ref, a)))
            new_contacts += sum(tuple(p) not in before for p in touching)  # formed since the build
            gap = np.zeros(c.n_pairs)
            K._pair_gaps(x, a["elements"], c._r, c._pairs, gap)
            rr = c._r[c._pairs[:, 0]] + c._r[c._pairs[:, 1]]
            lb = c._sigma * (c._g_ref + rr) - rr - c._disp_el[c._pairs[:, 0]] - c._disp_el[c._pairs[:, 1]]
            assert np.all(gap >= lb - 1e-15)
    assert kept > 40 and new_contacts > 20


def test_pair_groups_number_by_element_and_partner_chain():
    x, el = random_bundle(12, 15, seed=3)
    a = system_arrays(make_system(x, el))
    pairs = K._build_pairs(x, a["elements"], a["radius"], 5e-6, a["fibre"], a["s_lo"], a["s_hi"], 2.0)
    n_chain = int(a["chain"].max()) + 1
    ga, gb, n_grp = K._pair_groups(pairs, a["chain"], n_chain)
    keys = np.r_[pairs[:, 0] * n_chain + a["chain"][pairs[:, 1]], pairs[:, 1] * n_chain + a["chain"][pairs[:, 0]]]
    _, ref = np.unique(keys, return_inverse=True)  # ids ascending with (element, partner chain)
    assert n_grp == ref.max() + 1 and np.array_equal(np.r_[ga, gb], ref)
    n_el = len(a["elements"])
    for parts in ([0, n_el], [0, 7, 100, n_el], [0, 0, 50, 51, n_el]):  # element ranges, serial and threads
        for par in (False, True):
            ga2, gb2, n2 = K._pair_groups_parts(pairs, a["chain"], np.array(parts, np.int64), par)
            assert n2 == n_grp and np.array_equal(ga2, ga) and np.array_equal(gb2, gb)
    perm = np.random.default_rng(0).permutation(len(pairs))  # a list out of order: the same ids per pair
    ga3, gb3, n3 = K._pair_groups(np.ascontiguousarray(pairs[perm]), a["chain"], n_chain)
    assert n3 == n_grp and np.array_equal(ga3, ga[perm]) and np.array_equal(gb3, gb[perm])
    pairs2, gaps = K._build_pairs_gaps(x, a["elements"], a["radius"], 5e-6, a["fibre"], a["s_lo"], a["s_hi"], 2.0)
    g = np.zeros(len(pairs))
    K._pair_gaps(x, a["elements"], a["radius"], pairs, g)
    assert np.array_equal(pairs2, pairs) and np.array_equal(gaps, g)


# ---------------------------------------------------------------- broad phase over threads
def _broad_args(x, el, skin):
    a = system_arrays(make_system(x, el))
    return (x, a["elements"], a["radius"], skin, a["fibre"], a["s_lo"], a["s_hi"], 2.0)


def _same_list(got, ref):
    assert np.array_equal(got[0], ref[0])  # same pairs, same order
    assert np.array_equal(got[1].view(np.int64), ref[1].view(np.int64))  # bit-identical gaps


@pytest.mark.parametrize("n_chunks", [1, 3, 16])
def test_chunked_and_threaded_broad_phase_give_the_serial_list(n_chunks):
    x, el = random_bundle(30, 20, seed=7)
    args = _broad_args(x, el, 4e-6)
    ref = K._build_pairs_gaps(*args)
    assert len(ref[0]) > 300
    assert np.array_equal(ref[0], K._brute_force_pairs(*args))
    for par in (False, True):
        _same_list(K._build_pairs_gaps(*args, 2, n_chunks, par, 12, 2), ref)


def test_broad_phase_overflow_restart_gives_the_same_list():
    # room for 1 pair per element: most chunks overflow and are searched again (twice, three times)
    x, el = random_bundle(30, 20, seed=8)
    args = _broad_args(x, el, 4e-6)
    ref = K._build_pairs_gaps(*args)
    for par in (False, True):
        for n_chunks in (1, 5, 40):
            _same_list(K._build_pairs_gaps(*args, 2, n_chunks, par, 0, 2), ref)


@pytest.mark.parametrize("pairing", ["nodes", "groups"])
def test_parallel_rebuild_gives_the_serial_pair_list(pairing):
    x, el = random_bundle(120, 20, seed=9)  # 2,400 elements: the threaded rebuild
    lists = []
    for par in (False, True):
        c = BeamContact(friction=0.3, parallel=False, parallel_rebuild=par, pairing=pairing)
        c.prepare(make_system(x, el), np.full(len(x), 1e-10))
        assert c._par_rebuild == par and not c._par
        y = x + np.random.default_rng(1).normal(scale=1e-6, size=x.shape)
        c._rebuild(y)
        lists.append((c.pairs, c._g_ref.copy(), c._grp_a.copy(), c._grp_b.copy(), c._n_grp))
    assert len(lists[0][0]) > 1000
    _same_list(lists[1], lists[0])
    assert lists[1][4] == lists[0][4] and np.array_equal(lists[1][2], lists[0][2])
    assert np.array_equal(lists[1][3], lists[0][3])


def _with_transverse(x, el, n_across, seed):
    """A bundle plus ``n_across`` long single elements across it in various directions (oversize boxes)."""
    rng = np.random.default_rng(seed)
    xs, els = [x], [el]
    off = len(x)
    for k in range(n_across):
        d = np.zeros(3)
        d[k % 3] = 1.0
        d += rng.normal(scale=0.2, size=3)
        c = rng.uniform(-20e-6, 20e-6, 3) * [1, 1, 4]
        xs.append(np.array([c - 40e-6 * d, c + 40e-6 * d]))
        els.append(np.array([[off, off + 1]]))
        off += 2
    return np.vstack(xs), np.vstack(els)


@pytest.mark.parametrize("n_across", [1, 6])
def test_oversize_elements_among_axial_ones_match_brute_force(n_across):
    x, el = _with_transverse(*random_bundle(30, 20, seed=11, spread=20e-6), n_across, seed=n_across)
    args = _broad_args(x, el, 4e-6)
    ref = K._brute_force_pairs(*args)
    over = np.flatnonzero(np.isin(ref, np.arange(len(el) - n_across, len(el))).any(axis=1))
    assert len(over) >= 2 * n_across  # the transverse elements cross the bundle
    for frac in (0.0, 0.005, 0.05, 0.5):  # cells from the largest extent .. from the median
        for par in (False, True):
            got = K._build_pairs_gaps(*args, 2, 7, par, 12, 2, frac)
            assert np.array_equal(got[0], ref)
            _same_list(got, K._build_pairs_gaps(*args, 2, 1, False, 12, 2, 0.0))


def test_default_threads_for_large_models_only(monkeypatch):
    """parallel=None: threads from PARALLEL_MIN_ELEMENTS elements if numba has two or more."""
    import numba

    import solver.contact as C

    x, el = random_bundle(120, 20, seed=9)  # 2,400 elements
    xs, els = random_bundle(10, 20, seed=9)  # 200
    for n_thr in (1, 2):
        monkeypatch.setattr(numba, "get_num_threads", lambda n=n_thr: n)
        big = BeamContact(friction=0.3)
        big.prepare(make_system(x, el), np.full(len(x), 1e-10))
        small = BeamContact(friction=0.3)
        small.prepare(make_system(xs, els), np.full(len(xs), 1e-10))
        assert len(el) >= C.PARALLEL_MIN_ELEMENTS > len(els)
        assert big._par == (n_thr > 1) and big._par_rebuild == (n_thr > 1)
        assert not small._par and not small._par_rebuild


# ---------------------------------------------------------------- partial rebuilds
@pytest.mark.parametrize("n_across", [0, 4])
def test_hot_search_gives_the_full_lists_pairs_of_hot_elements(n_across):
    """The partial rebuild's search from a subset of elements finds exactly the full list's pairs
    that involve one of them, in the same order and with the same gaps; oversize elements
    (transverse ones here) are always searched."""
    x, el = random_bundle(30, 20, seed=11, spread=20e-6)
    if n_across:
        x, el = _with_transverse(x, el, n_across, seed=n_across)
    args = _broad_args(x, el, 4e-6)
    full = K._build_pairs_gaps(*args)
    rng = np.random.default_rng(4)
    for share in (0.0, 0.02, 0.3, 1.0):
        for par, n_chunks in ((False, 1), (True, 1), (False, 5), (True, 9)):  # (serial and threaded chunks)
            hot = rng.random(len(el)) < share
            asked = hot.copy()
            got = K._hot_pairs_gaps(*args, hot, par, 2, 0.005, n_chunks, 3)
            assert np.all(hot[asked])  # the asked ones stay marked
            if n_across:
                assert np.all(hot[len(el) - n_across:])  # the oversize ones are added
            sel = hot[full[0][:, 0]] | hot[full[0][:, 1]]
            _same_list(got, (full[0][sel], full[1][sel]))


def _fast_fibres_motion(x0, el, n_fast, seed):
    """Per step: slow random drift of every node plus a few whole fibres sweeping fast sideways
    through the bundle (as the fibres that set the largest residual in a stretched yarn)."""
    rng = np.random.default_rng(seed)
    fib = np.repeat(np.arange(len(el) // 12), 13)[: len(x0)]  # random_bundle(.., 12): 13 nodes each
    fast = np.isin(fib, rng.choice(fib.max() + 1, n_fast, replace=False))
    drift = rng.normal(size=x0.shape)
    dirs = rng.normal(size=(fib.max() + 1, 3)) * [1, 1, 0.2]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)

    def at(step):
        x = x0 + drift * 0.01e-6 * step
        x[fast] += dirs[fib[fast]] * 0.6e-6 * step
        return x
    return at, fast


@pytest.mark.parametrize("adaptive", [False, True])
def test_partial_rebuilds_hold_every_contact_and_give_the_full_rebuilds_forces(monkeypatch, adaptive):
    """Fast fibres use the skin up in a few steps while the rest barely moves: the list is then
    rebuilt partially (only the elements short of margin searched again). At every step every
    pair in contact is listed, every pair missing from the list had a gap above the sum of its
    elements' credits at the build (the invariant the skin test relies on), and the forces
    equal those of a contact that always rebuilds in full with one skin. With adaptive skins
    the fast fibres' elements get larger skins of their own."""
    import solver.contact as C

    x0, el = random_bundle(24, 12, seed=6, length=150e-6, spread=14e-6)
    skin = 3e-6
    a = system_arrays(make_system(x0, el))
    at, fast = _fast_fibres_motion(x0, el, 2, seed=6)
    full_only = _bundle_contact(x0, el, skin, adaptive=False)
    c = _bundle_contact(x0, el, skin, adaptive=adaptive)
    v = np.zeros_like(x0)
    n_touch = 0
    for step in range(1, 61):
        x = at(step)
        f = np.zeros_like(x0)
        c.add_forces(0.0, 1e-9, x, v, f, v)
        with monkeypatch.context() as m:
            m.setattr(C, "_PARTIAL_MAX_SHARE", -1.0)  # never partial
            f_full = np.zeros_like(x0)
            full_only.add_forces(0.0, 1e-9, x, v, f_full, v)
        np.testing.assert_allclose(f, f_full, rtol=0, atol=1e-12 * max(np.abs(f_full).max(), 1e-30))
        keys = set(map(tuple, c.pairs))
        touching = _all_touching(x, a)
        n_touch += len(touching)
        assert all(tuple(p) in keys for p in touching), step
        # the invariant at the build: missing pairs had gaps above c_i + c_j
        allp = K._brute_force_pairs(c._x_ref, a["elements"], c._r, C._SKIN_MAX_FACTOR * skin, a["fibre"],
                                    a["s_lo"], a["s_hi"], 2.0)
        missing = np.array([p for p in map(tuple, allp) if p not in keys], np.int64).reshape(-1, 2)
        if len(missing):
            g = np.zeros(len(missing))
            K._pair_gaps(c._x_ref, a["elements"], c._r, missing, g)
            assert np.all(g > c._credit[missing[:, 0]] + c._credit[missing[:, 1]] - 1e-15), step
    # partial ones (with adaptive skins the fast fibres' skins last: fewer), and the first full one
    assert c.n_partial_rebuilds >= (1 if adaptive else 5) and c.n_rebuilds > c.n_partial_rebuilds
    assert full_only.n_partial_rebuilds == 0 and n_touch > 100
    assert c._credit.min() >= 0.0 and np.all(c._credit <= 0.5 * c._skin_el)
    el_fast = fast[el[:, 0]]
    if adaptive:  # the fast fibres' elements have skins of their own, the slow ones about the skin
        slow = np.median(c._skin_el[~el_fast])
        assert np.median(c._skin_el[el_fast]) > 3 * slow and skin <= slow < 2 * skin
        assert c._skin_el.max() <= C._SKIN_MAX_FACTOR * skin * (1 + 1e-12)
    else:
        assert np.all(c._skin_el == skin)


def test_adaptive_skins_rebuild_less_often_and_resume_from_a_checkpoint():
    """The same fast fibres: fewer rebuilds with their own skins, and a contact restored from a
    state mid-way (skins, speeds and all) goes on with the same lists and forces."""
    x0, el = random_bundle(24, 12, seed=6, length=150e-6, spread=14e-6)
    at, _ = _fast_fibres_motion(x0, el, 2, seed=6)
    v = np.zeros_like(x0)
    runs = {}
    for adaptive in (False, True):
        c = _bundle_contact(x0, el, 3e-6, adaptive=adaptive)
        for step in range(1, 61):
            c.add_forces(0.0, 1e-9, at(step), v, np.zeros_like(x0), v)
            if step == 30:
                state = c.get_state()
        runs[adaptive] = c
    assert runs[True].n_rebuilds < 0.7 * runs[False].n_rebuilds, (runs[True].n_rebuilds, runs[False].n_rebuilds)
    c = _bundle_contact(x0, el, 3e-6, adaptive=True)
    c.set_state(state)
    ref = _bundle_contact(x0, el, 3e-6, adaptive=True)
    for step in range(1, 61):
        f_ref = np.zeros_like(x0)
        ref.add_forces(0.0, 1e-9, at(step), v, f_ref, v)
        if step > 30:
            f = np.zeros_like(x0)
            c.add_forces(0.0, 1e-9, at(step), v, f, v)
            np.testing.assert_array_equal(f, f_ref)
            assert np.array_equal(c.pairs, ref.pairs)
    assert np.array_equal(c._skin_el, ref._skin_el) and c.n_rebuilds == ref.n_rebuilds


def _segments(rng, ang):
    """Two 15 μm segments about 10 μm apart at angle ``ang`` [rad], jittered (12 coordinates)."""
    d = np.array([np.cos(ang), np.sin(ang) * np.cos(rng.uniform(0, 6.28)), np.sin(ang) * np.sin(rng.uniform(0, 6.28))])
    q0 = np.array([rng.uniform(-12, 12), rng.uniform(8, 11), rng.uniform(-2, 2)])
    return np.concatenate([np.zeros(3), [15.0, 0, 0], q0, q0 + 15 * d]) + rng.normal(size=12) * 0.3


def test_contact_point_of_nearly_parallel_segments_is_the_overlap_middle_and_its_gradient_exact():
    from ct2fibre._shared._segment_kernels import segment_closest_params, segment_contact_point

    rng = np.random.default_rng(1)
    # parallel, overlapping over [5, 15] of the first: the middle, s = 10 / 15; crossing: the exact points
    s, t, g = segment_contact_point(0, 0, 0, 15, 0, 0, 5, 10, 0, 20, 10, 0, True)
    assert (s, t) == pytest.approx((2 / 3, 1 / 3)) and g[9] == pytest.approx(0.0, abs=1e-12)
    X = np.array([0, 0, 0, 15, 0, 0, 7, -5, 10, 7, 8, 10.0])
    assert segment_contact_point(*X, False)[:2] == segment_closest_params(*X)
    worst = {"mid": 0.0, "blend": 0.0}
    for _ in range(300):  # ds/dx against central differences, below 5.7° and in the blend to 10°
        X = _segments(rng, rng.choice([0.0, 0.03, 0.08, 0.12, 0.15]))
        d, e = X[3:6] - X[:3], X[9:] - X[6:9]
        sin2 = 1 - (d @ e) ** 2 / (d @ d) / (e @ e)
        if sin2 >= 3e-2:
            assert segment_contact_point(*X, True)[2] == (0.0,) * 12  # exact points: no such term
            continue
        g = np.array(segment_contact_point(*X, True)[2])
        fd = np.array([(segment_contact_point(*(X + 1e-6 * u), False)[0]
                        - segment_contact_point(*(X - 1e-6 * u), False)[0]) / 2e-6 for u in np.eye(12)])
        key = "mid" if sin2 < 1e-2 else "blend"
        worst[key] = max(worst[key], float(np.abs(g - fd).max()))
    assert worst["mid"] < 1e-7 and worst["blend"] < 1e-6, worst


def test_contact_point_moves_continuously_through_the_blend():
    from ct2fibre._shared._segment_kernels import segment_contact_point

    # tilt the second segment in the plane from 0 to 14° (through 5.7° and 10°): no jump in s or t
    prev = None
    for ang in np.linspace(0.0, 0.25, 2001):
        q0 = np.array([4.0, 10.0, 0.0])
        s, t, _ = segment_contact_point(0, 0, 0, 15, 0, 0, *q0, *(q0 + 15 * np.array([np.cos(ang), -np.sin(ang), 0])),
                                        False)
        if prev is not None:
            assert abs(s - prev[0]) < 2e-3 and abs(t - prev[1]) < 2e-3, ang
        prev = (s, t)


def test_clipped_pair_keeps_the_moving_point_term():
    # a nearly parallel pair (contact point at the overlap middle) whose damping cancels its normal
    # force (p_fn = 0, p_fd = -f_el): the scatter still applies f_el (n . d1) ds/dx, and nothing else
    from solver._kernels import contact as K

    x = np.array([[0, 0, 0], [15e-6, 0, 0], [4e-6, 9e-6, 1e-7], [19e-6, 9.2e-6, -1e-7]], float)
    el = np.array([[0, 1], [2, 3]], np.int64)
    pairs = np.array([[0, 1]], np.int64)
    s, t, g = K._contact_point(*x.ravel(), True)
    assert any(v != 0.0 for v in g)  # the moving-point gradient is there (below 5.7°)
    d = (x[0] + s * (x[1] - x[0])) - (x[2] + t * (x[3] - x[2]))
    n = (d / np.linalg.norm(d))[None, :]
    f_el = 2e-3
    live = np.ones(1, np.uint8)

    def scatter(fn, fd):
        f = np.zeros((4, 3))
        K._scatter_forces(el, pairs, np.array([fn]), np.zeros((1, 3)), n, np.array([s]), np.array([t]), f, x,
                          np.array([fd]), True, live, np.array([0, 1], np.int64), np.zeros((0, 4, 3)))
        return f

    full = scatter(f_el, 0.0)  # the elastic force alone, acting
    direct = np.zeros((4, 3))
    for node, w in ((0, 1 - s), (1, s), (2, -(1 - t)), (3, -t)):
        direct[node] = w * f_el * n[0]
    clipped = scatter(0.0, -f_el)
    np.testing.assert_allclose(clipped, full - direct, rtol=1e-12, atol=1e-20)
    assert np.abs(clipped).max() > 0
    np.testing.assert_allclose(clipped.sum(axis=0), 0.0, atol=1e-18)  # internal: no net force
    assert not np.any(scatter(0.0, 0.0))  # no force at all: nothing


def test_scatter_in_parts_adds_the_same_forces_serial_and_threaded():
    # pair ranges into their own node buffers: bit for bit the same over threads, and the one-part
    # sum up to round-off
    rng = np.random.default_rng(5)
    n_f, m = 6, 10  # six chains of ten elements
    el = np.array([(f * (m + 1) + q, f * (m + 1) + q + 1) for f in range(n_f) for q in range(m)], np.int64)
    x = rng.normal(size=(n_f * (m + 1), 3)) * 1e-5
    e = el.shape[0]
    pairs = np.array(sorted({(int(i), int(j)) for i, j in rng.integers(0, e, (300, 2)) if i // m != j // m}),
                     np.int64)
    p = pairs.shape[0]
    p_fn = np.where(rng.random(p) < 0.7, rng.random(p), 0.0)
    p_fd = 0.1 * rng.normal(size=p)
    p_n, p_ft = rng.normal(size=(p, 3)), 0.1 * rng.normal(size=(p, 3))
    p_s, p_t = rng.random(p), rng.random(p)
    out = []
    for kern, parts in ((K._scatter_forces, 1), (K._scatter_forces, 3), (K._scatter_forces_par, 3)):
        f = np.full_like(x, 0.5)  # (added to what is there)
        bufs = np.full((parts - 1, x.shape[0], 3), np.nan)  # (zeroed by the kernel)
        n_act = kern(el, pairs, p_fn, p_ft, p_n, p_s, p_t, f, x, p_fd, True, np.ones(p, np.uint8),
                     (np.arange(parts + 1) * p) // parts, bufs)
        out.append((f, n_act))
    assert out[0][1] == out[1][1] == out[2][1] == int((p_fn > 0).sum())
    assert np.array_equal(out[1][0], out[2][0])
    np.testing.assert_allclose(out[1][0], out[0][0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(out[0][0].sum(axis=0), 0.5 * x.shape[0], rtol=1e-12)  # internal forces


@pytest.mark.parametrize("n_nodes", [5, 40, 3001])
def test_skin_test_over_threads_gives_the_serial_bits(n_nodes):
    """The skin test's passes run over fixed node and element ranges: threaded, the same
    bounds, sigmas, residuals and margins as serial, bit for bit (also with fewer nodes than ranges)."""
    rng = np.random.default_rng(n_nodes)
    x0 = np.column_stack([rng.normal(0, 50e-6, n_nodes), rng.normal(0, 50e-6, n_nodes),
                          np.linspace(0, 2e-3, n_nodes)])
    el = np.column_stack([np.arange(n_nodes - 1), np.arange(1, n_nodes)]).astype(np.int64)
    x = x0 * [1 - 3e-4, 1 - 3e-4, 1 + 1e-3] + rng.normal(size=x0.shape) * 0.05e-6
    x[:, 2] += 0.4e-6 * np.sin(x0[:, 2] / 150e-6)
    xc = x0.mean(0)
    d = x0 - xc
    minv, axis = np.linalg.pinv(d.T @ d), np.array([0.0, 0.0, 1.0])
    z = d @ axis
    out = {}
    for par in (False, True):
        got = []
        for skin in (5e-6, 0.2e-6):  # (the translations pass; the affine fit is needed)
            nd, de = np.zeros(n_nodes), np.zeros(len(el))
            got += [K._affine_skin_test(x, x0, xc, minv, skin, 10e-6, 8e-6, el, nd, de, np.zeros((6, 3)), par), nd, de]
        nd, de = np.zeros(n_nodes), np.zeros(len(el))
        got += [K._axial_map_residuals(x, x0, xc, minv, axis, z.min(), np.ptp(z) / 7, 7, el, nd, de,
                                       np.zeros((6, 3)), par), nd, de]
        margin = np.zeros(len(el))
        got += [K._credit_margins(np.full(len(el), 1e-6), np.full(len(el), 5e-6), de, 0.999, margin, par), margin]
        out[par] = got
    for a, b in zip(out[False], out[True]):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert out[False][0][1] == 1.0 and out[False][3][1] < 1.0  # translations kept; then the affine fit


def test_axial_map_bounds_every_pair_under_a_strain_wave():
    """The skin test's fitted map (affine plus a piecewise-linear field along the axis) on a
    bundle stretched non-uniformly along it (a strain wave, a lateral wave, contraction and
    jitter): every pair's gap now is at least ``sigma g0 - rho_i - rho_j`` (centrelines), and
    the residuals are smaller than the affine map's alone."""
    x0, el = random_bundle(10, 20, seed=4, length=300e-6, spread=12e-6)
    a = system_arrays(make_system(x0, el))
    pairs = np.array([(i, j) for i in range(len(el)) for j in range(i + 1, len(el))
                      if not set(el[i]) & set(el[j])], np.int64)
    zero = np.zeros(len(el))
    g0 = np.zeros(len(pairs))
    K._pair_gaps(x0, a["elements"], zero, pairs, g0)
    xc = x0.mean(0)
    d = x0 - xc
    mm = d.T @ d
    minv, axis = np.linalg.pinv(mm), np.linalg.eigh(mm)[1][:, -1]
    z = d @ axis
    rng = np.random.default_rng(4)
    for trial in range(12):
        amp, lam = rng.uniform(0.1e-6, 1.5e-6), rng.uniform(100e-6, 300e-6)
        x = x0.copy()
        x[:, 2] += amp * np.sin(2 * np.pi * x0[:, 2] / lam) + 2e-3 * x0[:, 2]
        x[:, 0] += 0.5 * amp * np.cos(2 * np.pi * x0[:, 2] / lam)
        x[:, :2] *= 1 - 5e-4
        x += rng.normal(size=x.shape) * 0.02e-6 * (trial % 3)
        n_slab = [1, 3, 8, 20][trial // 3]
        nd, de = np.zeros(len(x0)), np.zeros(len(el))
        sigma = K._axial_map_residuals(x, x0, xc, minv, axis, z.min(), np.ptp(z) / n_slab, n_slab, a["elements"],
                                       nd, de, np.zeros((6, 3)))
        g = np.zeros(len(pairs))
        K._pair_gaps(x, a["elements"], zero, pairs, g)
        assert np.all(g >= sigma * g0 - de[pairs[:, 0]] - de[pairs[:, 1]] - 1e-18), trial
        at_, b = np.zeros((3, 3)), np.zeros(3)
        K._lsq_map(x, x0, xc, minv, np.zeros((6, 3)), at_, b)
        aff = np.zeros(len(x0))
        K._map_residuals(x, x0, xc, at_, b, a["elements"], aff, np.zeros(len(el)))
        if n_slab >= 8 and trial % 3 == 0:  # (no jitter: the wave is what the affine map leaves)
            assert np.median(nd) < 0.5 * np.median(aff), trial
