"""Contact inside the explicit solver: verification cases (quick), energy balance, stability."""

import logging

import numpy as np
import pytest

from solver import BeamSystem, FixedNodes, Material, ReferencePoint, Simulation, SmoothRamp, SolverInstability
from solver.contact import BeamContact
from solver.verify.contact_cases import CASES, twisted_bundle

R = 5e-6


@pytest.mark.parametrize("name", ["capstan-rigid", "capstan-fibre", "stick-slip", "frictionless-impact", "strand-fixed",
                                  "strand-free"])
def test_verification_case_quick(name):
    rows = CASES[name](True)
    assert rows
    for r in rows:
        assert set(r) >= {"case", "error", "tolerance", "run_time_s", "passed"}
        assert r["case"] == name
        assert r["passed"], r
        assert 0 <= r["error"] <= r["tolerance"]
    if name.startswith("capstan"):
        # the load phase slides backwards: T_A / T_B = exp(mu theta) as well (looser: dynamic)
        assert all(r["backward_error"] < 0.05 for r in rows)
    if name == "capstan-fibre":  # every pairing, energy balance closed
        assert sorted({r["pairing"] for r in rows}) == ["groups", "node-chain", "nodes"]
        assert all(r["energy_balance_error"] < 1e-6 for r in rows)
    if name == "stick-slip":
        assert {r["pairing"] for r in rows} == {"nodes", "node-chain"}
        for r in rows:
            assert r["stick_displacement_m"] < r["stick_limit_m"]  # elastic stick below mu N
            assert r["dissipation_error"] < 0.01  # dissipation = friction work
    if name in ("frictionless-impact", "strand-fixed", "strand-free"):
        assert {r["pairing"] for r in rows} == {"nodes", "node-chain"}


def crossing(n=10, L=150e-6, z=2.2 * R):
    a = np.c_[np.linspace(-L / 2, L / 2, n + 1), np.zeros(n + 1), np.zeros(n + 1)]
    b = np.c_[np.zeros(n + 1), np.linspace(-L / 2, L / 2, n + 1), np.full(n + 1, z)]
    el = np.vstack([np.c_[np.arange(n), np.arange(1, n + 1)], np.c_[np.arange(n), np.arange(1, n + 1)] + n + 1])
    return BeamSystem.from_arrays(np.vstack([a, b]), el, R, Material.pet())


@pytest.mark.parametrize("mu,zeta", [(0.0, 0.0), (0.3, 0.1)])
def test_pressed_crossing_energy_balance(mu, zeta):
    """A rigid fibre pressed into a clamped one and dragged sideways: energy balance closes."""
    n = 10
    s = crossing(n)
    c = BeamContact(friction=mu, damping_ratio=zeta)
    rp = ReferencePoint(np.arange(n + 1, 2 * n + 2), displacement=SmoothRamp((1e-6, 0, -4e-6), 1e-5))
    sim = Simulation(s, [FixedNodes([0, n]), rp], [c], mass_scaling=1e4, energy_tolerance=0.02)
    peak = []
    sim.run(2e-5, n_records=20, callback=lambda _: peak.append(int(c.outputs()["contact_count"])))
    e = sim.energies()
    assert max(peak) >= 1
    assert e["energy_balance_error"] < 0.01
    if mu > 0:
        assert e["friction_dissipated_J"] > 0 and e["contact_damping_J"] > 0
    assert sim.dt <= 0.8 * c.stable_dt() * (1 + 1e-9)


def dense_bundle(n_fibres=7, n_el=12, compaction=0.97):
    x0, el, fib = twisted_bundle(n_fibres, n_el, radius_m=R, compaction=compaction, surface_angle_deg=20)
    return BeamSystem.from_arrays(x0, el, R, Material.pet(), element_fibre=fib), n_el + 1


def bundle_bcs(n_fibres, n_nodes, strain=0.02, duration=2e-5):
    bottom = np.arange(n_fibres) * n_nodes
    top = bottom + n_nodes - 1
    return [ReferencePoint(bottom, fixed=True),
            ReferencePoint(top, displacement=SmoothRamp((0, 0, strain * 3 * R * (n_nodes - 1)), duration))]


@pytest.mark.parametrize("mu,penalty,mode", [(1.0, 1.0, "report"), (0.3, 1.0, "ramp")])
def test_dense_bundle_stays_clean_with_high_friction_or_stiff_penalty(mu, penalty, mode, caplog):
    """mu = 1 and penalty x 100 on an overclosed 7-fibre bundle: the step follows the penalty, no blow-up."""
    s, nn = dense_bundle()
    c = BeamContact(friction=mu, penalty_scale=penalty, overclosure=mode, overclosure_ramp_s=5e-6)
    with caplog.at_level(logging.WARNING, logger="solver.contact"):
        sim = Simulation(s, bundle_bcs(7, nn), [c], mass_scaling=1e4, damping_per_s=2e5)
    assert c.initial_overclosures["count"] > 0  # reported ...
    assert "overclosure" in caplog.text  # ... and logged
    sim.run(2e-5, n_records=4)
    e = sim.energies()
    assert np.isfinite(sim.x).all()
    assert e["energy_balance_error"] < 0.05
    assert int(c.outputs()["contact_count"]) > 0
    assert sim.dt <= 0.8 * c.stable_dt() * (1 + 1e-9)


def test_heavy_contact_damping_shortens_the_step_and_keeps_the_balance():
    """Contact damping 1 on the dense bundle: the step shortens by the damped factor and the energy
    balance stays closed (at the undamped step it was 1.04e-3, against 3.1e-5 with damping 0.3)."""
    from solver.contact import damped_step_factor

    s, nn = dense_bundle()
    sims = {}
    for zeta in (0.3, 1.0):
        c = BeamContact(friction=0.3, damping_ratio=zeta, pairing="groups", overclosure="keep")
        sims[zeta] = Simulation(s, bundle_bcs(7, nn), [c], mass_scaling=1e4)
        sims[zeta].run(4e-5)
    assert sims[1.0].dt == pytest.approx(damped_step_factor(1.0) * sims[0.3].dt, rel=1e-12)
    assert sims[1.0].energies()["energy_balance_error"] < 1e-4  # (measured 6.2e-6)
    assert sims[0.3].energies()["energy_balance_error"] < 1e-4


@pytest.mark.parametrize("mode", ["report", "ramp"])
def test_stiff_penalty_runs_or_stops_cleanly(mode):
    """Penalty x 100 pushing 1 um overclosures apart: the step follows the penalty; the run either
    finishes with a closed energy balance or stops with a diagnosis (never NaN, never silently)."""
    s, nn = dense_bundle()
    c = BeamContact(friction=1.0, penalty_scale=100.0, overclosure=mode, overclosure_ramp_s=5e-6)
    sim = Simulation(s, bundle_bcs(7, nn), [c], mass_scaling=1e4, damping_per_s=2e5)
    assert sim.dt <= 0.8 * c.stable_dt() * (1 + 1e-9)
    ref = BeamContact(friction=1.0)
    ref.prepare(s, sim.mass_kg)
    assert c.stable_dt() == pytest.approx(0.1 * ref.stable_dt())  # sqrt(m / 100 k)
    try:
        sim.run(2e-5)
    except SolverInstability as exc:
        assert exc.diagnosis and exc.n_steps > 0
    else:
        assert sim.energies()["energy_balance_error"] < 0.05
    assert np.isfinite(sim.x).all()


def test_too_large_forced_step_stops_cleanly():
    s, nn = dense_bundle()
    c = BeamContact(friction=0.3, penalty_scale=100.0, overclosure="report")
    probe = Simulation(s, bundle_bcs(7, nn), [BeamContact(friction=0.3)], mass_scaling=1e4)
    dt = probe.dt  # fine for the default penalty, 10x too large for penalty x 100
    sim = Simulation(s, bundle_bcs(7, nn), [c], mass_scaling=1e4, dt_s=dt, check_every=20)
    with pytest.raises(SolverInstability) as exc:
        sim.run(2e-4)
    # a clean stop with a smaller suggested step (by then the blow-up has also loaded the elements,
    # so the diagnosis may name an element or the contact penalty)
    assert "penalty too stiff" in str(exc.value) or "time step too large" in str(exc.value)
    assert exc.value.suggested_dt_s < dt


def test_kept_overclosures_put_no_energy_in():
    s, nn = dense_bundle(compaction=0.95)
    c = BeamContact(friction=0.3, overclosure="keep")
    sim = Simulation(s, [ReferencePoint(np.arange(7) * nn, fixed=True)], [c], mass_scaling=1e4)
    sim.run(1e-5)
    e = sim.energies()
    assert c.initial_overclosures["count"] > 10 and c.initial_overclosures["max_depth_m"] > 0.04 * R
    assert e["initial_J"] < 1e-30  # beams at rest and stress-free contact: nothing stored at t = 0
    assert e["kinetic_J"] < 1e-30 and e["contact_elastic_J"] < 1e-30
    # the same bundle with "report" pushes the fibres apart: that energy is booked as initial energy
    c2 = BeamContact(friction=0.3, overclosure="report")
    sim2 = Simulation(s, [ReferencePoint(np.arange(7) * nn, fixed=True)], [c2], mass_scaling=1e4)
    sim2.run(1e-5)
    e2 = sim2.energies()
    assert e2["initial_J"] > 0 and e2["energy_balance_error"] < 0.05


def test_outputs_study_measures_in_a_bundle():
    s, nn = dense_bundle()
    c = BeamContact(friction=0.3)
    sim = Simulation(s, bundle_bcs(7, nn), [c], mass_scaling=1e4, damping_per_s=2e5)
    sim.run(1e-5)
    o = c.outputs()
    inc = o["in_contact"]
    assert int(o["nodes_in_contact"]) == int(inc.sum()) > 0
    fib = np.repeat(np.arange(7), nn)
    for f in range(7):
        k = int(inc[fib == f].sum())
        assert o["fibre_nodes_in_contact"][f] == k
        if k:
            assert o["fibre_mean_normal_force_N"][f] == pytest.approx(o["normal_force_N"][fib == f].sum() / k)
            assert o["fibre_mean_friction_force_N"][f] == pytest.approx(o["friction_force_N"][fib == f].sum() / k)
    # every pair force reaches two fibres: per-fibre totals add up to twice the pair total
    assert o["fibre_normal_force_N"].sum() == pytest.approx(2 * c._p_fn.sum())


def test_costello_reference_limits():
    """Straight wires (alpha = 90 deg): F = E (A1 + 6 A2), no torque; free ends are softer than fixed."""
    from solver.verify.contact_cases import costello_strand

    E, G = 7.02e9, 2.6e9
    straight = costello_strand(6e-6, 5e-6, np.pi / 2, E, G, rotation="fixed")
    assert straight["F_per_strain_N"] == pytest.approx(E * np.pi * (36e-12 + 6 * 25e-12))
    assert abs(straight["M_per_strain_Nm"]) < 1e-18
    fixed = costello_strand(6e-6, 5e-6, np.radians(75), E, G, rotation="fixed")
    free = costello_strand(6e-6, 5e-6, np.radians(75), E, G, rotation="free")
    assert free["F_per_strain_N"] < fixed["F_per_strain_N"] < straight["F_per_strain_N"]
    assert abs(free["M_per_strain_Nm"]) < 1e-15 and abs(fixed["twist_per_strain_rad_m"]) < 1e-6


def test_history_row_matches_outputs():
    s, nn = dense_bundle()
    c = BeamContact(friction=0.3)
    sim = Simulation(s, bundle_bcs(7, nn), [c], mass_scaling=1e4, damping_per_s=2e5)
    rows = []
    sim.run(1e-5, n_records=3, callback=lambda _: rows.append(c.history_row()))
    o = c.outputs()
    last = rows[-1]
    assert last["contact_count"] == int(o["contact_count"]) > 0
    assert last["nodes_in_contact"] == int(o["nodes_in_contact"])
    assert last["friction_dissipated_J"] == pytest.approx(c.energies()["friction_dissipated_J"])
    assert [r["friction_dissipated_J"] for r in rows] == sorted(r["friction_dissipated_J"] for r in rows)


def test_group_side_weights_fine_side_carries_a_coarse_partner():
    from solver.contact import group_side_weights

    length = np.array([1.0, 1.0, 1.5, 10.0, 10.0])
    radius = np.full(5, 0.1)
    w = group_side_weights(length, radius, np.array([0, 0, 1, 2, 2]), 3)
    assert np.array_equal(w, [[0.5, 0.5, 1.0], [0.5, 0.5, 1.0], [0.0, 0.0, 0.5]])
    assert np.array_equal(w + w.T, np.ones((3, 3)))
    # a thick core with short elements is coarse too: its circumference counts (pi r)
    w = group_side_weights(np.array([1.0, 1.0]), np.array([0.1, 5.0]), np.array([0, 1]), 2)
    assert w[0, 1] == 1.0 and w[1, 0] == 0.0


def test_capstan_fibre_shared_weights_hard_minimum_hops_soft_minimum_closes(monkeypatch):
    # the diagnosis: with weight 1/2 from the core's side, the core element's one (hard) group
    # minimum hops between the ~25 near-equal contacts of the wrapped fibre: the balance opens by
    # several % (at the undamped contact step, before the damped step factor: past the 5 %
    # tolerance, a stop); a soft minimum half the fibre radius wide shares the force among them and
    # closes the balance (the default, 1 % of the median radius = 2 nm, is too narrow for this
    # contrived case; the scenes use the fine side's groups only, which pass)
    from solver import contact
    from solver.verify.contact_cases import capstan_case

    # (48 elements per turn, the case's earlier default: the hops there trip the energy check)
    monkeypatch.setattr(contact, "group_side_weights", lambda length, r, chain, n: np.full((n, n), 0.5))
    hard = capstan_case(np.pi, 0.3, partner="fibre", pairing="groups", smoothing_m=0.0, elements_per_turn=48)
    soft = capstan_case(np.pi, 0.3, partner="fibre", pairing="groups", smoothing_m=1e-7, elements_per_turn=48)
    assert hard["energy_balance_error"] > 0.01  # (measured 3.5 %)
    assert soft["energy_balance_error"] < 1e-5 and soft["error"] < 0.02 and soft["backward_error"] < 0.02
    monkeypatch.undo()
    assert capstan_case(np.pi, 0.3, partner="fibre", pairing="groups")["energy_balance_error"] < 1e-6


def test_parallel_pair_kernel_gives_the_serial_results(monkeypatch):
    # passes 1 and 3 and the scatter's parts over threads: the same forces (bit-identical), energies
    # are reductions
    import solver.contact as sc

    monkeypatch.setattr(sc, "SCATTER_PARTS_MIN_PAIRS", 0)
    runs = []
    for par in (False, True):
        x0, el, fib = twisted_bundle(7, 12, radius_m=R, compaction=0.98)
        s = BeamSystem.from_arrays(x0, el, R, Material.pet(), element_fibre=fib)
        c = BeamContact(friction=0.3, pairing="groups", overclosure="keep", parallel=par)
        top = np.arange(7) * 13 + 12
        sim = Simulation(s, [FixedNodes(np.arange(7) * 13), ReferencePoint(top, displacement=SmoothRamp(
            (2e-6, 1e-6, 0), 2e-6))], [c], mass_scaling=100.0)
        sim.run(2e-6, n_records=2)
        runs.append((sim.x.copy(), sim.energies(), c.n_active))
    (x0_, e0, a0), (x1, e1, a1) = runs
    assert a0 > 10 and a0 == a1
    assert np.array_equal(x0_, x1)
    assert e0.keys() == e1.keys()
    for key in e0:
        assert e1[key] == pytest.approx(e0[key], rel=1e-12, abs=1e-12 * abs(e0["external_work_J"])), key


def test_parallel_rebuild_gives_the_serial_run(monkeypatch):
    # the pair lists rebuilt over threads are the serial ones: the same run, bit for bit
    import solver.contact as sc

    monkeypatch.setattr(sc, "PARALLEL_REBUILD_MIN_ELEMENTS", 0)
    runs = []
    for par in (False, True):
        x0, el, fib = twisted_bundle(7, 12, radius_m=R, compaction=0.98)
        s = BeamSystem.from_arrays(x0, el, R, Material.pet(), element_fibre=fib)
        c = BeamContact(friction=0.3, pairing="groups", overclosure="keep", parallel_rebuild=par, skin_m=0.2 * R)
        top = np.arange(7) * 13 + 12
        sim = Simulation(s, [FixedNodes(np.arange(7) * 13), ReferencePoint(top, displacement=SmoothRamp(
            (4e-6, 2e-6, 0), 2e-6))], [c], mass_scaling=100.0)
        sim.run(2e-6, n_records=2)
        assert c._par_rebuild == par
        runs.append((sim.x.copy(), sim.energies(), c.n_rebuilds, c.n_active))
    (x0_, e0, r0, a0), (x1, e1, r1, a1) = runs
    assert r0 > 3 and r0 == r1 and a0 > 10 and a0 == a1
    assert np.array_equal(x0_, x1)
    assert e0 == e1
