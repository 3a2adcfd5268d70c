"""Energy balance of contacts sliding over the nodes of kinked fibres with stepped radii.

Two causes made the tracked yarn's tension run stop with an energy-balance error:

* tracked fibres have one radius per element, neighbouring radii differ by up to ~15 %: a
  contact whose closest point passed a node saw its gap jump by the difference;
* with the node rules (``pairing="nodes"``), contacts between kinked, nearly parallel chains
  switch on and off at a finite depth as the minima swap between element pairs.
"""

import numpy as np
import pytest

from solver import BeamSystem, FixedNodes, Material, ReferencePoint, Simulation, SmoothRamp
from solver.contact import BeamContact, contact_radii

R = 5e-6


def stepped_crossing(n=10, L=150e-6):
    """A clamped zigzag fibre with radii alternating R / 1.2 R, and a straight fibre across it."""
    xa = np.linspace(-L / 2, L / 2, n + 1)
    a = np.c_[xa, np.zeros(n + 1), 0.3 * R * (np.arange(n + 1) % 2)]
    b = np.c_[np.full(n + 1, -0.4 * L / n), np.linspace(-L / 2, L / 2, n + 1), np.full(n + 1, 2.35 * R)]
    el = np.vstack([np.c_[np.arange(n), np.arange(1, n + 1)], np.c_[np.arange(n), np.arange(1, n + 1)] + n + 1])
    r = np.full(2 * n, R)
    r[:n:2] = 1.2 * R
    return BeamSystem.from_arrays(np.vstack([a, b]), el, r, Material.pet()), n


def drag_over_nodes(mode, mu, pairing="nodes"):
    """Press the straight fibre (rigid) into the zigzag one and drag it over three nodes."""
    s, n = stepped_crossing()
    c = BeamContact(friction=mu, contact_radius=mode, pairing=pairing)
    rp = ReferencePoint(np.arange(n + 1, 2 * n + 2), displacement=SmoothRamp((48e-6, 0, -2e-6), 4e-5))
    sim = Simulation(s, [FixedNodes([0, n]), rp], [c], mass_scaling=30.0, energy_tolerance=1e9)
    active = []
    sim.run(4e-5, n_records=40, callback=lambda _: active.append(int(c.outputs()["contact_count"])))
    return sim.energies(), active


@pytest.mark.parametrize("mu,pairing", [(0.0, "nodes"), (0.3, "nodes"), (0.0, "groups"), (0.3, "groups")])
def test_contact_sliding_over_radius_steps_conserves_energy(mu, pairing):
    e, active = drag_over_nodes("fibre", mu, pairing)
    assert sum(a > 0 for a in active) >= 15  # in contact most of the drag
    assert e["energy_balance_error"] < 0.01
    if mu > 0:
        assert e["friction_dissipated_J"] > 0.5 * e["external_work_J"]


def test_element_radii_break_the_balance_at_radius_steps():
    # the per-element surface steps at the nodes: the first diagnosis of the yarn-tension stop
    e, _ = drag_over_nodes("element", 0.0)
    assert e["energy_balance_error"] > 0.05
    # a group minimum is continuous even over stepped radii
    e, _ = drag_over_nodes("element", 0.0, "groups")
    assert e["energy_balance_error"] < 0.03


def kinked_pair(n=8, L=120e-6, amp=0.4):
    """Two zigzag chains on top of each other, nearly parallel, kinks staggered."""
    h = L / n
    xa = np.linspace(-L / 2, L / 2, n + 1)
    a = np.c_[xa, amp * R * (np.arange(n + 1) % 2), np.zeros(n + 1)]
    b = np.c_[xa + 0.37 * h, amp * R * ((np.arange(n + 1) + 1) % 2), np.full(n + 1, 2.0 * R)]
    el = np.vstack([np.c_[np.arange(n), np.arange(1, n + 1)], np.c_[np.arange(n), np.arange(1, n + 1)] + n + 1])
    return BeamSystem.from_arrays(np.vstack([a, b]), el, R, Material.pet()), n, h


def slide_kinked(pairing, mu):
    """Press the upper chain (rigid) onto the clamped lower one and slide it 1.5 elements along."""
    s, n, h = kinked_pair()
    c = BeamContact(friction=mu, pairing=pairing)
    rp = ReferencePoint(np.arange(n + 1, 2 * n + 2), displacement=SmoothRamp((1.5 * h, 0, -0.3 * R), 4e-5))
    sim = Simulation(s, [FixedNodes([0, n]), rp], [c], mass_scaling=30.0, energy_tolerance=1e9)
    active = []
    sim.run(4e-5, n_records=40, callback=lambda _: active.append(int(c.outputs()["contact_count"])))
    return sim.energies(), active


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_kinked_chains_sliding_along_each_other_conserve_energy_with_groups(mu):
    e, active = slide_kinked("groups", mu)
    assert max(active) >= 4 and sum(a > 0 for a in active) >= 30  # several contacts all along
    assert e["energy_balance_error"] < 1e-3
    if mu > 0:
        assert e["friction_dissipated_J"] > 0.5 * e["external_work_J"]


def test_node_rules_switch_contacts_at_depth_between_kinked_chains():
    # the diagnosis of the yarn-tension stop: minima swapping between element pairs
    e, _ = slide_kinked("nodes", 0.0)
    assert e["energy_balance_error"] > 0.1


def test_contact_radii_one_per_chain():
    r = np.array([1.0, 1.2, 0.9, 2.0, 2.5])
    chain = np.array([0, 0, 0, 1, 1])
    assert np.array_equal(contact_radii(r, chain, "fibre"), [0.9, 0.9, 0.9, 2.0, 2.0])
    assert np.array_equal(contact_radii(r, chain, "element"), r)
    with pytest.raises(Exception, match="contact_radius"):
        contact_radii(r, chain, "node")
    with pytest.raises(Exception, match="contact_radius"):
        BeamContact(contact_radius="median")
    with pytest.raises(Exception, match="pairing"):
        BeamContact(pairing="rules")


# ---------------------------------------------------------------- soft group minimum
def _line_contact(n=8, L=120e-6, depth=0.05):
    """Two straight, slightly crossed chains pressed together along their length (a line contact:
    every element of one sees several near-equal pairs with the other)."""
    xa = np.linspace(-L / 2, L / 2, n + 1)
    a = np.c_[xa, np.zeros(n + 1), np.zeros(n + 1)]
    b = np.c_[xa + 0.31 * L / n, 0.02 * xa, np.full(n + 1, (2.0 - depth) * R)]
    el = np.vstack([np.c_[np.arange(n), np.arange(1, n + 1)], np.c_[np.arange(n), np.arange(1, n + 1)] + n + 1])
    return BeamSystem.from_arrays(np.vstack([a, b]), el, R, Material.pet())


def _contact_at(system, x, smoothing):
    c = BeamContact(friction=0.0, pairing="groups", overclosure="report", smoothing_m=smoothing, damping_ratio=0.0)
    c.prepare(system, np.full(len(x), 1e-9))
    f = np.zeros_like(x)
    c.add_forces(0.0, 1e-9, x, np.zeros_like(x), f, np.zeros_like(x))
    return c, f


@pytest.mark.parametrize("smoothing", [0.002 * R, 0.01 * R])
def test_soft_group_minimum_force_is_the_gradient_of_its_energy(smoothing):
    # a conservative potential: central differences of the stored energy give the forces
    s = _line_contact()
    rng = np.random.default_rng(3)
    x = s.x0 + rng.normal(scale=0.01 * R, size=s.x0.shape)
    c, f = _contact_at(s, x, smoothing)
    assert c.n_active > 8
    h = 1e-4 * smoothing
    for node, d in [(2, 2), (4, 2), (5, 1), (12, 2), (13, 0)]:
        e = []
        for sgn in (1, -1):
            xp = x.copy()
            xp[node, d] += sgn * h
            e.append(_contact_at(s, xp, smoothing)[0].energies()["contact_elastic_J"])
        assert -(e[0] - e[1]) / (2 * h) == pytest.approx(f[node, d], rel=1e-4, abs=1e-9 * np.abs(f).max())


def test_soft_group_minimum_forces_move_continuously_over_kinks():
    # slide the upper zigzag chain along the lower one in steps of h / 200: with the hard minimum
    # the nodal forces jump where a group's minimising pair hops (kinks, near-equal pairs),
    # with the soft one they change by about as much as between any two positions
    s, n, h = kinked_pair()
    jumps = {}
    for smoothing in (0.0, 0.01 * R):
        fs = []
        for dx in np.linspace(0.0, h, 201):
            x = s.x0.copy()
            x[n + 1:, 0] += dx
            x[n + 1:, 2] -= 0.3 * R
            fs.append(_contact_at(s, x, smoothing)[1])
        fs = np.array(fs)
        jumps[smoothing] = np.abs(np.diff(fs, axis=0)).max() / np.abs(fs).max()
    assert jumps[0.0] > 0.2  # measured 0.40
    assert jumps[0.01 * R] < 0.03  # measured 0.012 (median step 0.0026)
    with pytest.raises(Exception, match="smoothing_m"):
        BeamContact(smoothing_m=-1.0)
