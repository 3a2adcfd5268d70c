"""Rigid planes and cylinders as force providers, under prescribed motions."""

import numpy as np
import pytest

from ct2fibre._shared.errors import InputError
from solver.walls import RigidCylinder, RigidPlane

from .test_contact import R, chain, make_system, run_prescribed


def fibre_over_floor(z):
    x0 = chain((0, 0, z), (40e-6, 0, z), 4)
    return x0, np.c_[np.arange(4), np.arange(1, 5)]


def test_plane_penalty_reaction_and_energy():
    x0, el = fibre_over_floor(R + 1e-6)
    w = RigidPlane((0, 0, 0), (0, 0, 2), damping_ratio=0.0, name="floor")
    w.prepare(make_system(x0, el), np.full(5, 1e-9))
    delta = 0.3e-6

    def x_of_t(t):
        x = x0.copy()
        x[:, 2] -= (1e-6 + delta) * min(t, 1.0)
        return x

    f, work = run_prescribed(w, x_of_t, 1.0, 500)
    assert np.allclose(f[-1][:, 2], w.stiffness_N_m * delta)
    assert w.reaction_force_N == pytest.approx([0, 0, -5 * w.stiffness_N_m * delta])
    e = w.energies()
    assert set(e) == {"floor_elastic_J", "floor_damping_J", "floor_friction_J", "floor_motion_J"}
    assert sum(e.values()) == pytest.approx(work, rel=1e-3)
    assert w.outputs()["in_contact"].all()


def test_moving_frictional_plane_drags_nodes_and_books_its_work():
    # a plane moving along x under a pressed fibre: friction mu N per node, the plane's work
    # goes into the fibre minus what friction dissipates
    x0, el = fibre_over_floor(R - 0.2e-6)
    mu = 0.4
    w = RigidPlane((0, 0, 0), (0, 0, 1), velocity=(1e-6, 0, 0), friction=mu, damping_ratio=0.0)
    w.prepare(make_system(x0, el), np.full(5, 1e-9))
    f, work = run_prescribed(w, lambda t: x0.copy(), 10.0, 2000)  # nodes held, plane slides 10 um
    N = w.stiffness_N_m * 0.2e-6
    assert np.allclose(f[-1][:, 0], mu * N)  # friction drags the nodes along +x
    e = w.energies()
    assert work == 0.0  # nodes do not move
    slip = 10e-6 - mu * N / w.tangential_stiffness_N_m
    assert e["plane_friction_J"] == pytest.approx(5 * mu * N * slip, rel=1e-2)
    e0 = 5 * 0.5 * w.stiffness_N_m * 0.2e-6**2  # stored by the initial overclosure, not by work
    assert sum(e.values()) - e0 == pytest.approx(0.0, abs=1e-3 * e["plane_friction_J"])


def test_plane_with_motion_callable():
    x0, el = fibre_over_floor(R + 0.5e-6)
    w = RigidPlane((0, 0, 0), (0, 0, 1), motion=lambda t: (0, 0, 1e-6 * t), damping_ratio=0.0)
    w.prepare(make_system(x0, el), np.full(5, 1e-9))
    f, _ = run_prescribed(w, lambda t: x0.copy(), 1.0, 100)
    assert np.allclose(f[-1][:, 2], w.stiffness_N_m * 0.5e-6)
    assert w.energies()["plane_motion_J"] < 0  # the plane did work on the fibre


def test_cylinder_outside_and_inside():
    Rc = 50e-6
    ang = np.linspace(0, np.pi, 9)
    ring = np.c_[(Rc + R - 0.1e-6) * np.cos(ang), (Rc + R - 0.1e-6) * np.sin(ang), np.zeros(9)]
    el = np.c_[np.arange(8), np.arange(1, 9)]
    c = RigidCylinder((0, 0, 0), (0, 0, 1), Rc, damping_ratio=0.0)
    c.prepare(make_system(ring, el), np.full(9, 1e-9))
    f = np.zeros_like(ring)
    c.add_forces(0.0, 1e-9, ring, np.zeros_like(ring), f, f.copy())
    radial = np.einsum("ij,ij->i", f[:, :2], ring[:, :2]) / np.linalg.norm(ring[:, :2], axis=1)
    assert np.allclose(radial, c.stiffness_N_m * 0.1e-6)  # pushed outward
    tube = RigidCylinder((0, 0, 0), (0, 0, 1), Rc + 2 * R - 0.2e-6, inside=True, damping_ratio=0.0)
    tube.prepare(make_system(ring, el), np.full(9, 1e-9))
    f = np.zeros_like(ring)
    tube.add_forces(0.0, 1e-9, ring, np.zeros_like(ring), f, f.copy())
    radial = np.einsum("ij,ij->i", f[:, :2], ring[:, :2]) / np.linalg.norm(ring[:, :2], axis=1)
    assert np.allclose(radial, -tube.stiffness_N_m * 0.1e-6)  # pushed inward


def test_wall_bad_inputs():
    with pytest.raises(InputError, match="normal"):
        RigidPlane((0, 0, 0), (0, 0, 0))
    with pytest.raises(InputError, match="point"):
        RigidPlane((0, 0), (0, 0, 1))
    with pytest.raises(InputError, match="radius"):
        RigidCylinder((0, 0, 0), (0, 0, 1), -1.0)
    with pytest.raises(InputError, match="either"):
        RigidPlane((0, 0, 0), (0, 0, 1), velocity=(1, 0, 0), motion=lambda t: (0, 0, 0))
    w = RigidPlane((0, 0, 0), (0, 0, 1), nodes=[0, 99])
    x0, el = fibre_over_floor(R)
    with pytest.raises(InputError, match="nodes"):
        w.prepare(make_system(x0, el), np.ones(5))


def drag_over_floor(mu, z0, zeta=0.1):
    """A fibre pressed onto a frictional floor by nodal loads and dragged 30 um by one end."""
    from solver import BeamSystem, Material, NodalLoad, ReferencePoint, Simulation, SmoothRamp

    n = 10
    x0 = np.c_[np.linspace(0, 100e-6, n + 1), np.zeros(n + 1), np.full(n + 1, z0)]
    s = BeamSystem.from_arrays(x0, np.c_[np.arange(n), np.arange(1, n + 1)], R, Material.pet())
    w = RigidPlane((0, 0, 0), (0, 0, 1), friction=mu, damping_ratio=zeta, name="floor")
    bcs = [NodalLoad(np.arange(1, n + 1), force_N=(0, 0, -2e-4)),
           ReferencePoint([0], displacement=SmoothRamp((30e-6, 0, 0), 4e-5))]
    sim = Simulation(s, bcs, [w], mass_scaling=30.0, energy_tolerance=1e9)
    sim.run(4e-5, n_records=10)
    return sim.energies(), w.stiffness_N_m


@pytest.mark.parametrize("z0,zeta,tol", [(R, 0.1, 1e-7), (R - 0.1e-6, 0.1, 1e-3), (R - 0.1e-6, 0.0, 5e-3)])
def test_sliding_on_a_frictional_floor_closes_the_energy_balance(z0, zeta, tol):
    # damping and friction work centred at v_{n-1/2} and v_{n+1/2} (as the integrator's work of a
    # force), initial overclosure booked at t = 0, released stick springs booked as dissipation.
    # Before (work at v_{n-1/2} only, overclosure and releases not booked): 4.4e-5, 2.4e-2, 3.5e-2.
    e, kn = drag_over_floor(0.3, z0, zeta)
    assert e["floor_friction_J"] > 0.9 * e["external_work_J"]  # the drag is mostly friction
    assert e["energy_balance_error"] < tol
    if z0 < R:
        assert e["initial_J"] == pytest.approx(11 * 0.5 * kn * 0.1e-6**2, rel=1e-9)  # 11 nodes overclosed
