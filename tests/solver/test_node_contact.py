"""The node-to-chain contact (``NodeChainContact``, ``[contact] pairing = "node-chain"``)."""

from __future__ import annotations

import logging
import math
from types import SimpleNamespace

import numpy as np
import pytest

from ct2fibre._shared.errors import InputError
from solver import FixedNodes, NodeChainContact, ReferencePoint, Simulation, SmoothRamp
from solver.scene import scene_from_dict
from tests.solver.test_contact_energy import kinked_pair
from tests.solver.test_contact_sim import bundle_bcs, dense_bundle

R = 5e-6


def wavy_pair(n=20, sep=9.5e-6):
    """Two wavy, nearly parallel fibres overlapping along most of their length (2 chains)."""
    z = np.linspace(0, 3e-4, n + 1)
    a = np.c_[1e-6 * np.sin(z / 5e-5), 0 * z, z]
    b = np.c_[sep + 1e-6 * np.cos(z / 4e-5), 1e-6 * np.sin(z / 3e-5), z + 3e-6]
    el = np.r_[np.c_[np.arange(n), np.arange(1, n + 1)], n + 1 + np.c_[np.arange(n), np.arange(1, n + 1)]]
    x0 = np.r_[a, b]
    rest = np.linalg.norm(x0[el[:, 1]] - x0[el[:, 0]], axis=1)
    return x0, el, rest


def polyline_energy(x, el, rest, kn, n_chain_nodes, radii=(R, R), factor=1.0, slave=0):
    """Brute force: sum over nodes and the other chain of (w kn / 2) min(d - r_0 - r_1, 0)^2, w =
    ``factor`` times the node's share of the median element length, over the nodes of chain
    ``slave`` only (one side), or ``factor`` / 2 times it over both chains' (``slave=None``)."""
    chain = np.r_[np.zeros(n_chain_nodes, int), np.ones(n_chain_nodes, int)]
    share = np.zeros(len(x))
    np.add.at(share, el[:, 0], 0.5 * rest)
    np.add.at(share, el[:, 1], 0.5 * rest)
    share /= np.median(rest)
    e = 0.0
    for a in range(len(x)):
        if slave is not None and chain[a] != slave:
            continue
        d = np.inf
        for b0, b1 in el:
            if chain[b0] == chain[a]:
                continue
            u = x[b1] - x[b0]
            t = np.clip((x[a] - x[b0]) @ u / (u @ u), 0, 1)
            d = min(d, np.linalg.norm(x[a] - x[b0] - t * u))
        g = d - radii[0] - radii[1]
        if g < 0:
            e += (0.25 if slave is None else 0.5) * factor * share[a] * kn * g * g
    return e


def make_system(x0, el, rest=None, radius=R):
    return SimpleNamespace(x0=x0, elements=el, radius_m=radius, element_fibre=None, rest_length_m=rest,
                           material=SimpleNamespace(E1_Pa=7.02e9))


@pytest.mark.parametrize("sides", ["one", "both"])
def test_force_is_the_gradient_of_the_node_to_polyline_energy(sides):
    """One side: the nodes of chain 0 (the same size as chain 1, the lower fibre id) alone."""
    x0, el, rest = wavy_pair()
    kn = 1e4
    slave = 0 if sides == "one" else None
    c = NodeChainContact(friction=0.0, damping_ratio=0.0, stiffness_N_m=kn, sides=sides)
    c.prepare(make_system(x0, el, rest), np.full(len(x0), 1e-9))
    assert c.initial_overclosures["count"] > 10
    f = np.zeros_like(x0)
    c.add_forces(0.0, 1e-9, x0, np.zeros_like(x0), f, None)
    e = c.energies()["contact_elastic_J"]
    assert e == pytest.approx(polyline_energy(x0, el, rest, kn, 21, slave=slave), rel=1e-12)
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * np.abs(f).max()  # action = reaction
    h = 1e-11
    rng = np.random.default_rng(3)
    for k in rng.choice(len(x0), 8, replace=False):
        for d in range(3):
            xp, xm = x0.copy(), x0.copy()
            xp[k, d] += h
            xm[k, d] -= h
            fd = -(polyline_energy(xp, el, rest, kn, 21, slave=slave)
                   - polyline_energy(xm, el, rest, kn, 21, slave=slave)) / (2 * h)
            assert fd == pytest.approx(f[k, d], abs=1e-5 * np.abs(f).max())


def test_default_penalty_follows_the_thinner_fibre_and_keeps_the_step():
    """Chains of radius R and 0.8 R (masses as r^2): each entry's spring is the default penalty
    times (min r / median r)^2, so the thin chain's light nodes set no shorter step than with
    one radius; an explicit stiffness stays the same for all."""
    x0, el, rest = wavy_pair(sep=8.5e-6)
    r_el = np.r_[np.full(20, R), np.full(20, 0.8 * R)]
    m_node = np.r_[np.full(21, 1e-9), np.full(21, 0.64e-9)]
    sys_mixed = make_system(x0, el, rest, radius=r_el)
    c = NodeChainContact(friction=0.0, damping_ratio=0.0)
    c.prepare(sys_mixed, m_node)
    assert c.initial_overclosures["count"] > 10
    c.add_forces(0.0, 1e-9, x0, np.zeros_like(x0), np.zeros_like(x0), None)
    # (one side: the thinner chain 1, of the smaller contact size)
    e = polyline_energy(x0, el, rest, c.stiffness_N_m, 21, radii=(R, 0.8 * R), factor=(0.8 / 0.9) ** 2, slave=1)
    assert c.energies()["contact_elastic_J"] == pytest.approx(e, rel=1e-12)
    uniform = NodeChainContact(friction=0.0, damping_ratio=0.0)
    uniform.prepare(make_system(x0, el, rest), np.full(len(x0), 1e-9))
    assert c.stable_dt() == pytest.approx(uniform.stable_dt(), rel=1e-12)
    explicit = NodeChainContact(friction=0.0, damping_ratio=0.0, stiffness_N_m=c.stiffness_N_m)
    explicit.prepare(sys_mixed, m_node)  # one spring for all: the thin chain's nodes set the step
    assert explicit.stable_dt() == pytest.approx(math.sqrt(0.64 / 0.81) * uniform.stable_dt(), rel=1e-12)


@pytest.mark.parametrize("sides", ["one", "both"])
def test_entries_hold_every_node_and_partner_chain_in_contact(sides):
    x0, el, rest = wavy_pair(sep=8.5e-6)
    c = NodeChainContact(friction=0.0, sides=sides)
    c.prepare(make_system(x0, el, rest), np.full(len(x0), 1e-9))
    keys = list(zip(c._e_node.tolist(), c._e_chain.tolist()))
    assert keys == sorted(set(keys))  # unique, sorted by node then chain
    assert all(c._node_chain[a] != b for a, b in keys)  # two fibres: no self entries
    # every node within contact distance of the other fibre has an entry (all of them here;
    # one side: those of the first fibre, both chains of one size)
    model_nodes = {int(c._perm_n[a]) for a, _ in keys}
    assert model_nodes == set(range(21 if sides == "one" else len(x0)))
    q = c.n_entries
    assert np.allclose(c._e_w[:q], (1.0 if sides == "one" else 0.5) * c._node_len[c._e_node[:q]] / c._l_med)


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_kinked_chains_sliding_along_each_other_conserve_energy(mu):
    """The case the node rules fail (energy error > 0.1): contacts never switch at depth here."""
    s, n, h = kinked_pair()
    c = NodeChainContact(friction=mu)
    rp = ReferencePoint(np.arange(n + 1, 2 * n + 2), displacement=SmoothRamp((1.5 * h, 0, -0.3 * R), 4e-5))
    sim = Simulation(s, [FixedNodes([0, n]), rp], [c], mass_scaling=30.0, energy_tolerance=1e9)
    active = []
    sim.run(4e-5, n_records=40, callback=lambda _: active.append(int(c.outputs()["contact_count"])))
    e = sim.energies()
    assert max(active) >= 4 and sum(a > 0 for a in active) >= 30
    assert e["energy_balance_error"] < 1e-3
    if mu > 0:
        assert e["friction_dissipated_J"] > 0.5 * e["external_work_J"]


def test_verification_cases_pass_with_the_node_chain_contact():
    from solver.verify.contact_cases import capstan_case, impact_case, stick_slip_case

    r = impact_case(0.8, pairing="node-chain")
    assert r["touched"] and r["separated"] and r["error"] < 2e-3  # (measured 4.7e-4; groups 1.6e-3)
    r = stick_slip_case(0.3, pairing="node-chain")
    assert abs(r["onset_ratio"] - 1) < 0.05 and r["dissipation_error"] < 0.01  # (1.013, 1.0e-4)
    assert r["stick_displacement_m"] < r["stick_limit_m"]
    r = capstan_case(math.pi, 0.3, partner="fibre", pairing="node-chain")
    assert r["error"] < 0.02 and r["energy_balance_error"] < 1e-4  # (0.21 %, 2.4e-7)


def test_strand_passes_with_the_nodes_touching_and_shows_the_sampling_limit_with_chords():
    """Wires touching the core at their nodes: the node contact matches Costello. With the pair
    contact's set-up (chord middles touching, nodes a sagitta off the core) it misses most of the
    line contact and the strand is too soft (the documented sampling limit)."""
    from solver.verify.contact_cases import strand_case

    kw = dict(n_lays=1.0, elements_per_lay=24, penalty_scale=10.0, n_transits=30.0)
    r = strand_case("fixed", pairing="node-chain", **kw)
    assert r["error_F"] < 0.05 and r["error_2"] < 0.1  # (measured 1.2 %, 2.4 %; groups 3.4 %, 8.8 %)
    r = strand_case("fixed", pairing="node-chain", touch="chords", **kw)
    assert r["error_F"] > 0.1  # (measured 0.20)


def test_state_round_trip_reproduces_forces():
    x0, el, rest = wavy_pair(sep=9.8e-6)

    def x_of_t(t):
        x = x0.copy()
        x[21:, 0] -= 0.6e-6 * min(t, 1.0)
        x[21:, 2] += 4e-6 * max(0.0, t - 1.0)
        return x

    cs = []
    for _ in range(2):
        c = NodeChainContact(friction=0.3)
        c.prepare(make_system(x0, el, rest), np.full(len(x0), 1e-9))
        cs.append(c)
    t = 0.0
    for k in range(240):
        t1 = 0.005 * (k + 1)
        cs[0].add_forces(t1, 0.005, x_of_t(t1), (x_of_t(t1) - x_of_t(t)) / 0.005, np.zeros_like(x0), None)
        t = t1
    assert cs[0].outputs()["sliding_count"] > 0  # history to carry
    cs[1].set_state(cs[0].get_state())
    fs = []
    for c in cs:
        f = np.zeros_like(x0)
        c.add_forces(1.205, 0.005, x_of_t(1.205), (x_of_t(1.205) - x_of_t(1.2)) / 0.005, f, None)
        fs.append(f)
    assert np.array_equal(fs[0], fs[1])
    assert cs[0].energies() == cs[1].energies()
    with pytest.raises(InputError, match="node-chain"):
        from solver import BeamContact

        b = BeamContact()
        b.prepare(make_system(x0, el, rest), np.full(len(x0), 1e-9))
        cs[0].set_state(b.get_state())
    with pytest.raises(InputError, match='pairing = "node-chain" in the scene'):  # and the other way
        b.set_state(cs[0].get_state())


def test_threads_give_the_serial_forces_and_overclosures_kept_put_no_energy_in():
    s, nn = dense_bundle(compaction=0.95)
    runs = {}
    for par in (False, True):
        c = NodeChainContact(friction=0.3, overclosure="keep", parallel=par, damping_ratio=0.3)
        sim = Simulation(s, bundle_bcs(7, nn), [c], mass_scaling=1e4)
        e0 = sim.energies()
        sim.run(2e-5)
        runs[par] = (sim.x.copy(), sim.energies(), c)
    assert c.initial_overclosures["count"] > 10
    assert e0["initial_J"] < 1e-30 and e0["contact_elastic_J"] < 1e-30  # kept stress-free
    assert np.array_equal(runs[False][0], runs[True][0])
    e = runs[False][1]
    assert e["energy_balance_error"] < 1e-3
    assert int(runs[False][2].outputs()["contact_count"]) > 0


@pytest.mark.parametrize("sides", ["one", "both"])
@pytest.mark.parametrize("mu,penalty", [(1.0, 1.0), (0.3, 100.0)])
def test_dense_bundle_with_high_friction_or_stiff_penalty_stays_clean(mu, penalty, sides, caplog):
    """μ = 1, or the penalty x 100 (the contact's step then sets the run's), from one side or both."""
    s, nn = dense_bundle()
    c = NodeChainContact(friction=mu, penalty_scale=penalty, overclosure="report", sides=sides)
    with caplog.at_level(logging.WARNING, logger="solver.contact"):
        sim = Simulation(s, bundle_bcs(7, nn), [c], mass_scaling=1e4, damping_per_s=2e5)
    assert "overclosure" in caplog.text
    sim.run(2e-5, n_records=4)
    assert np.isfinite(sim.x).all()
    assert sim.energies()["energy_balance_error"] < 0.05
    assert sim.dt <= 0.8 * c.stable_dt() * (1 + 1e-9)


def test_bad_inputs_name_the_problem():
    with pytest.raises(InputError, match="ramp"):
        NodeChainContact(overclosure="ramp", overclosure_ramp_s=1e-5)
    with pytest.raises(InputError, match="smoothing_m"):
        NodeChainContact(smoothing_m=1e-8)
    base = {"name": "x", "geometry": {"helix": {"n_fibres": 3, "length_um": 200}},
            "load": {"kind": "bundle-tension"}}
    with pytest.raises(InputError, match=r"\[contact\] overclosure"):
        scene_from_dict({**base, "contact": {"pairing": "node-chain", "overclosure": "ramp"}})
    with pytest.raises(InputError, match="smoothing_um"):
        scene_from_dict({**base, "contact": {"pairing": "node-chain", "smoothing_um": 0.1}})
    with pytest.raises(InputError, match="node-chain"):  # the allowed values are listed
        scene_from_dict({**base, "contact": {"pairing": "nodechain"}})


def test_bundle_scene_with_node_chain_pairing_matches_groups(tmp_path):
    from solver.scenes import run_scene

    out = {}
    for pairing in ("groups", "node-chain"):
        scene = scene_from_dict({
            "name": pairing, "geometry": {"fibre_radius_um": 5, "element_length_um": 25,
                                          "helix": {"n_fibres": 7, "length_um": 600, "twist_turns_per_cm": 34}},
            "contact": {"friction": 0.3, "penalty_scale": 4.0, "pairing": pairing},
            "load": {"kind": "bundle-tension", "strain": 0.03, "mass_scaling": 1e5},
            "output": {"history": ["force", "energy", "contact"], "frames": 0, "records": 6, "renders": False}})
        res = run_scene(scene, tmp_path / pairing)
        assert res.status == "complete"
        out[pairing] = res.summary
    f_g = out["groups"]["final_force_N"]
    f_n = out["node-chain"]["final_force_N"]
    assert f_n == pytest.approx(f_g, rel=0.05)


@pytest.mark.parametrize("adaptive", [False, True])
def test_partial_rebuilds_splice_the_entries_of_a_rebuild_from_the_merged_list(monkeypatch, adaptive):
    """Fast fibres sweeping through a slowly drifting bundle: the node-chain contact rebuilds
    partially, building again only the entries of the nodes whose elements' pairs changed. After
    every step the entries (node, chain), their tracked elements and friction history equal
    those of entries rebuilt from the merged pair list, their gap bounds are lower bounds of
    the gaps, and the forces are those of a contact that always rebuilds in full (with one skin;
    with adaptive skins the fast fibres' last longer: fewer partial rebuilds)."""
    import solver.contact as C
    import solver._kernels.contact as K
    import solver._kernels.contact_node as KN
    from tests.solver.test_contact import _fast_fibres_motion, random_bundle

    x0, el = random_bundle(24, 12, seed=6, length=150e-6, spread=14e-6)
    sys_ = make_system(x0, el)
    at, _ = _fast_fibres_motion(x0, el, 2, seed=6)
    cs = []
    for adapt in (adaptive, False):
        c = NodeChainContact(friction=0.3, skin_m=3e-6, adaptive_skin=adapt)
        c.prepare(sys_, np.full(len(x0), 1e-9))
        cs.append(c)
    c, full_only = cs
    x_prev = x0
    n_touch = 0
    for step in range(1, 61):
        x = at(step)
        v = (x - x_prev) / 1e-6
        x_prev = x
        parts = c.n_partial_rebuilds
        f = np.zeros_like(x0)
        c.add_forces(0.0, 1e-6, x, v, f, None)
        with monkeypatch.context() as m:
            m.setattr(C, "_PARTIAL_MAX_SHARE", -1.0)  # never partial
            f_full = np.zeros_like(x0)
            full_only.add_forces(0.0, 1e-6, x, v, f_full, None)
        np.testing.assert_allclose(f, f_full, rtol=0, atol=1e-9 * max(np.abs(f_full).max(), 1e-30))
        n_touch += int((c._e_fn > 0).sum())
        if c.n_partial_rebuilds > parts:  # the spliced entries against a rebuild from the merged list
            g = np.zeros(len(c.pairs))
            K._pair_gaps(c._x_ref, c._el, c._r, c._pairs, g)
            node, chain, seed, g0 = KN._build_entries(c._pairs, g, c._el, c._chain, c._side_weight, c._node_el)
            assert np.array_equal(node, c._e_node) and np.array_equal(chain, c._e_chain)
            assert np.all(c._e_g0 <= g0 + 1e-15)
            w = c._side_weight[c._node_chain[node], chain] * (c._node_len[node] / c._l_med)
            assert np.array_equal(w, c._e_w)
    assert c.n_partial_rebuilds >= (1 if adaptive else 5) and full_only.n_partial_rebuilds == 0 and n_touch > 100


def test_partial_pairs_merge_and_mark_the_pairs_that_changed():
    import solver._kernels.contact as K

    rng = np.random.default_rng(3)
    n_el = 40
    for _ in range(30):
        allp = np.array([(i, j) for i in range(n_el) for j in range(i + 1, n_el)], np.int64)
        old = allp[rng.random(len(allp)) < 0.2]
        hot = rng.random(n_el) < 0.2
        cand = allp[hot[allp[:, 0]] | hot[allp[:, 1]]]
        new_hot = cand[rng.random(len(cand)) < 0.3]
        pairs, changed, _ = K._merge_pairs(old, hot, new_hot)
        keep = old[~(hot[old[:, 0]] | hot[old[:, 1]])]
        want = np.array(sorted(set(map(tuple, keep)) | set(map(tuple, new_hot))), np.int64).reshape(-1, 2)
        assert np.array_equal(pairs, want)
        old_h = set(map(tuple, old[hot[old[:, 0]] | hot[old[:, 1]]]))
        diff = old_h ^ set(map(tuple, new_hot))
        mark = np.zeros(n_el, bool)
        for i, j in diff:
            mark[[i, j]] = True
        assert np.array_equal(changed, mark)


def test_memory_order_gives_the_model_order_run_and_states_in_model_numbers(monkeypatch):
    """The contact's slab order (nodes of a slab together) against the model's fibre-by-fibre
    order: the same run up to round-off (the forces add in another order), outputs, pairs and
    checkpoints in the model's numbers, and a state loads into either."""
    import solver.node_contact as NC

    s, nn = dense_bundle(compaction=0.95)  # 7 fibres, 180 um: two slabs
    runs = {}
    for order in ("slabs", "model"):
        if order == "model":
            monkeypatch.setattr(NC, "_ORDER_SLAB_ELEMENTS", 1e9)  # one slab: the model's order
        c = NodeChainContact(friction=0.3)
        sim = Simulation(s, bundle_bcs(7, nn), [c], mass_scaling=1e4)
        ident = np.array_equal(c._perm_n, np.arange(len(s.x0)))
        assert ident == (order == "model")
        sim.run(1e-5)
        runs[order] = (sim, c)
    (s1, c1), (s2, c2) = runs["slabs"], runs["model"]
    scale = np.abs(s2.x - s.x0).max()
    assert np.abs(s1.x - s2.x).max() < 1e-9 * scale
    o1, o2 = c1.outputs(), c2.outputs()
    assert int(o1["contact_count"]) == int(o2["contact_count"]) > 0
    assert np.allclose(o1["normal_force_N"], o2["normal_force_N"], rtol=1e-6, atol=1e-9 * o2["normal_force_N"].max())
    assert np.array_equal(c1.pairs, c2.pairs)
    st1, st2 = c1.get_state(), c2.get_state()
    for key in ("pairs", "e_node", "e_chain", "e_seg", "e_live"):
        assert np.array_equal(st1[key], st2[key]), key
    assert np.allclose(st1["ut"], st2["ut"], atol=1e-9 * np.abs(st2["ut"]).max())
    c2.set_state(st1)  # a state of the slab order into the model's order, and back: the same numbers
    c1.set_state(c2.get_state())
    back = c1.get_state()
    for key, val in st1.items():
        assert np.array_equal(np.asarray(val), np.asarray(back[key])), key


def test_one_side_halves_the_entries_and_keeps_the_bundle_run_and_the_step():
    """``sides="one"`` against ``"both"`` on the overclosed 7-fibre bundle in tension (μ 0.3): half
    the entries, each pair of fibres seen from one side only, the same step, the same end
    force and energy balance within the stated tolerances."""
    s, nn = dense_bundle(compaction=0.95)
    runs = {}
    for sides in ("one", "both"):
        c = NodeChainContact(friction=0.3, sides=sides)
        bcs = bundle_bcs(7, nn)
        sim = Simulation(s, bcs, [c], mass_scaling=1e4)
        sim.run(2e-5, n_records=4)
        runs[sides] = (sim, c, bcs[1])
    (s1, c1, rp1), (s2, c2, rp2) = runs["one"], runs["both"]
    assert c1.stable_dt() == pytest.approx(c2.stable_dt(), rel=1e-12)
    assert s1.n_steps == s2.n_steps
    st = c1.get_state()
    assert st["sides"] == "one"
    fib = s.element_fibre
    node_fibre = np.zeros(len(s.x0), int)
    node_fibre[s.elements[:, 0]] = fib
    node_fibre[s.elements[:, 1]] = fib
    seen = set(zip(node_fibre[st["e_node"]].tolist(), st["e_chain"].tolist()))
    assert seen and not any((b, a) in seen for a, b in seen if a != b)  # one side of each pair
    assert 0.4 < c1.n_entries / c2.n_entries < 0.6
    f1 = np.linalg.norm(s1.reaction(rp1)[0])
    f2 = np.linalg.norm(s2.reaction(rp2)[0])
    # measured: 0.0478 against 0.0482 N; energy errors 2.4e-3 and 1.6e-3 (the overclosures pushed
    # apart in 38 steps); nodes 0.29 um apart at most, 0.06 R
    assert f1 == pytest.approx(f2, rel=0.03)
    for sim in (s1, s2):
        assert sim.energies()["energy_balance_error"] < 0.01
    assert np.abs(s1.x - s2.x).max() < 0.1 * R


def test_one_side_keeps_self_contact_and_coarse_partners_and_states_say_their_sides():
    import solver.node_contact as NC

    w = np.array([[0.5, 0.5, 1.0], [0.5, 0.5, 1.0], [0.0, 0.0, 0.5]])  # chain 2 coarse
    one = NC._one_side(w, np.array([2.0, 1.0, 9.0]), np.array([0, 1, 2]))
    assert np.array_equal(one, [[0.5, 0.0, 1.0], [1.0, 0.5, 1.0], [0.0, 0.0, 0.5]])  # chain 1 finer
    tie = NC._one_side(w, np.array([1.0, 1.0, 9.0]), np.array([5, 3, 2]))
    assert np.array_equal(tie[:2, :2], [[0.5, 0.0], [1.0, 0.5]])  # a tie: the lower fibre id (3)
    with pytest.raises(InputError, match="sides"):
        NodeChainContact(sides="single")
    x0, el, rest = wavy_pair(sep=8.5e-6)
    both = NodeChainContact(friction=0.3, sides="both")
    both.prepare(make_system(x0, el, rest), np.full(len(x0), 1e-9))
    state = both.get_state()
    c = NodeChainContact(friction=0.3, sides="one")
    c.prepare(make_system(x0, el, rest), np.full(len(x0), 1e-9))
    with pytest.raises(InputError, match='sides = "both"'):
        c.set_state(state)
    state.pop("sides")  # (a state from before 2026-12-25: both sides)
    with pytest.raises(InputError, match='sides = "both"'):
        c.set_state(state)
    both.set_state(state)
    base = {"name": "x", "geometry": {"helix": {"n_fibres": 3, "length_um": 200}},
            "load": {"kind": "bundle-tension"}}
    with pytest.raises(InputError, match=r"\[contact\] sides"):
        scene_from_dict({**base, "contact": {"pairing": "groups", "sides": "one"}})
    with pytest.raises(InputError, match="'both'"):  # the allowed values are listed
        scene_from_dict({**base, "contact": {"sides": "two"}})
    from solver.scenes._common import contact_providers

    sc = scene_from_dict({**base, "contact": {"sides": "both"}})
    assert contact_providers(sc)[0].sides == "both"
    assert contact_providers(scene_from_dict({**base, "contact": {}}))[0].sides == "auto"
    auto = NodeChainContact(friction=0.3)  # nearly parallel fibres: one side
    auto.prepare(make_system(x0, el, rest), np.full(len(x0), 1e-9))
    assert auto.sides_used == "one"
    auto.set_state(state)  # a state from before 2026-12-25: "auto" resumes it with both sides
    assert auto.sides_used == "both" and auto.n_entries == both.n_entries
    shear = scene_from_dict({"name": "x", "geometry": {"sve": {"side_length_radii": 8, "replicates": 1}},
                             "load": {"kind": "sve-shear"}, "contact": {"sides": "one"}})
    with pytest.raises(InputError, match='sides = "one"'):
        contact_providers(shear)


def test_auto_sides_run_one_side_in_a_yarn_and_both_where_fibres_cross(monkeypatch):
    """``sides="auto"``: the first list's sampling error decides: the ring-spun phantom yarn's
    fibres lie within a few degrees of their partners (one side), the helical bundle's ring
    crosses its straight core at ~18° with 25 um elements (both)."""
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from _yarn_scene import ring_spun_case
    from solver.scenes._geometry import scene_geometry
    from solver.scenes.yarn_tension import build_tension
    from tests.solver.test_scenes_tension import _tension

    yarn = ring_spun_case(0.1, contact={"friction": 0.3, "pairing": "node-chain"}).sim.providers[0]
    assert yarn.sides == "auto" and yarn.sides_used == "one"
    sc = _tension("bundle-tension", n=7, twist=50.0, mu=0.3, cut=True, length=400.0)
    bundle = build_tension(sc, scene_geometry(sc)).sim.providers[0]
    assert bundle.sides_used == "both"
    assert bundle.get_state()["sides"] == "both"
    x0, el, rest = wavy_pair(sep=40e-6)  # nothing within the skin at the start: nothing to judge by
    apart = NodeChainContact(friction=0.3)
    apart.prepare(make_system(x0, el, rest), np.full(len(x0), 1e-9))
    assert apart.n_entries == 0 and apart.sides_used == "both"
