"""Beam element and integrator: closed-form statics, energy conservation, reactions, rotations."""

import math

import numpy as np
import pytest

from ct2fibre._shared.errors import InputError
from solver import (BeamSystem, FixedNodes, Material, NodalLoad, ReferencePoint, Simulation,
                    SmoothRamp)

R = 5e-6
MAT = Material.pet()


def straight(n, length=1e-4, axis=2, radius=R, mat=MAT):
    s = np.linspace(0.0, length, n + 1)
    x = np.zeros((n + 1, 3))
    x[:, axis] = s
    return BeamSystem.from_arrays(x, np.c_[np.arange(n), np.arange(1, n + 1)], radius, mat)


def section(mat=MAT, r=R):
    A = math.pi * r**2
    I = 0.25 * math.pi * r**4
    return mat.E1_Pa * A, mat.E1_Pa * I, mat.G12_Pa * 2 * I, mat.shear_correction * mat.G12_Pa * A


def test_static_tension_recovers_E1():
    n, L = 10, 1e-4
    s = straight(n, L)
    u = 1e-3 * L
    top = ReferencePoint([n], displacement=SmoothRamp(vector_m=(0, 0, u), duration_s=2e-6))
    bot = FixedNodes([0])
    sim = Simulation(s, bcs=[bot, top], quasi_static=True)
    sim.run(6e-6)
    F, M = sim.reaction(top)
    EA = section()[0]
    E_rec = F[2] * L / (u * math.pi * R**2)
    assert E_rec == pytest.approx(MAT.E1_Pa, rel=1e-4)
    # bottom reaction balances the top one; no moments in pure tension
    Fb, Mb = sim.reaction(bot)
    np.testing.assert_allclose(Fb, -F, atol=1e-9 * EA * 1e-3)
    assert np.abs(M).max() < 1e-12 * EA * L
    res = sim.element_results()
    np.testing.assert_allclose(res["axial_force_N"], EA * u / L, rtol=1e-4)
    np.testing.assert_allclose(res["max_principal_stress_Pa"], MAT.E1_Pa * u / L, rtol=1e-4)
    assert 6e-6 <= sim.t < 6e-6 + sim.dt


def test_free_vibration_conserves_energy():
    n = 12
    s = straight(n, 1e-4)
    sim = Simulation(s, bcs=[FixedNodes([0])], check_every=50)
    # initial velocity field: transverse and axial, plus a spin (rotations)
    z = s.x0[:, 2] / 1e-4
    sim.v[:, 0] = 0.05 * z**2
    sim.v[:, 2] = 0.02 * z
    sim.omega[:, 2] = 1e3 * z
    h = sim.run(2e-6, n_records=20)
    total = h["kinetic_J"] + h["internal_J"]
    assert h["internal_J"].max() > 0.2 * total[0]  # energy really changes form
    assert np.ptp(total) / total[0] < 1e-3
    assert h["energy_balance_error"].max() < 1e-3
    assert h["damping_J"].max() == 0.0


def test_mass_damping_dissipates_and_balances():
    s = straight(8)
    sim = Simulation(s, bcs=[FixedNodes([0])], damping_per_s=1e6, check_every=50)
    sim.v[:, 0] = 0.05 * s.x0[:, 2] / 1e-4
    h = sim.run(3e-6, n_records=10)
    assert h["kinetic_J"][-1] + h["internal_J"][-1] < 0.5 * h["kinetic_J"][0]
    assert h["damping_J"][-1] > 0.4 * h["kinetic_J"][0]
    assert h["energy_balance_error"].max() < 1e-3


def test_cantilever_tip_force_timoshenko():
    n, L = 20, 2e-4
    s = straight(n, L)
    EA, EI, GJ, kGA = section()
    P = 1e-4 * 3 * EI / L**2  # tip deflection ~ 1e-4 L
    sim = Simulation(s, bcs=[FixedNodes([0]), NodalLoad([n], force_N=(P, 0, 0), amplitude=SmoothRamp.unit(5e-6))],
                     quasi_static=True)
    sim.run(1e-4)
    delta = sim.x[n, 0]
    exact = P * L**3 / (3 * EI) + P * L / kGA
    assert delta == pytest.approx(exact, rel=2e-3)
    F, M = sim.reaction(sim.bcs[0])
    assert F[0] == pytest.approx(-P, rel=1e-3)
    assert M[1] == pytest.approx(-P * L, rel=2e-3)  # moment about the root: -(L e3 x P e1)
    res = sim.element_results()
    assert res["bending_moment_Nm"][0] == pytest.approx(P * (L - 0.5 * L / n), rel=2e-3)


def test_torsion_and_free_reference_point():
    n, L = 10, 1e-4
    s = straight(n, L)
    EA, EI, GJ, kGA = section()
    T = 0.01 * GJ / L  # 0.01 rad
    sim = Simulation(s, bcs=[FixedNodes([0]), NodalLoad([n], moment_Nm=(0, 0, T), amplitude=SmoothRamp.unit(2e-6))],
                     quasi_static=True)
    sim.run(5e-5)
    q = sim.rotations[n]
    angle = 2 * math.atan2(q[3], q[0])
    assert angle == pytest.approx(T * L / GJ, rel=1e-3)
    assert abs(sim.element_results()["torque_Nm"][0]) == pytest.approx(T, rel=1e-3)


def test_reference_point_restricted_vs_free_rotation():
    """Transverse end displacement: clamped-guided (restricted) vs pinned-like (free) end."""
    n, L = 20, 2e-4
    s = straight(n, L)
    EA, EI, GJ, kGA = section()
    d = 1e-4 * L
    out = {}
    for rot in ("restricted", "free"):
        top = ReferencePoint([n], rotation=rot, displacement=SmoothRamp(vector_m=(d, 0, 0), duration_s=5e-6))
        sim = Simulation(s, bcs=[FixedNodes([0]), top], quasi_static=True)
        sim.run(1e-4)
        out[rot] = sim.reaction(top)
    # guided end: F = 12 EI d / L^3 (+ shear), M = F L / 2; free rotation: F = 3 EI d / L^3, M = 0
    F_r, M_r = out["restricted"]
    F_f, M_f = out["free"]
    k_guided = 1.0 / (L**3 / (12 * EI) + L / kGA)
    k_cant = 1.0 / (L**3 / (3 * EI) + L / kGA)
    assert F_r[0] == pytest.approx(k_guided * d, rel=3e-3)
    assert abs(M_r[1]) == pytest.approx(0.5 * k_guided * d * L, rel=3e-3)
    assert F_f[0] == pytest.approx(k_cant * d, rel=3e-3)
    assert np.abs(M_f).max() == 0.0


def test_large_rotation_roll_up_full_circle():
    """End moment M = 2 pi EI / L bends the cantilever into a full circle: the tip returns to the root."""
    n, L = 24, 2e-4
    s = straight(n, L)
    EA, EI, GJ, kGA = section()
    M = 2 * math.pi * EI / L
    sim = Simulation(s, bcs=[FixedNodes([0]), NodalLoad([n], moment_Nm=(0, M, 0), amplitude=SmoothRamp.unit(2e-5))],
                     quasi_static=True, max_kinetic_ratio=10.0)
    sim.run(1.2e-4)
    tip = sim.x[n]
    assert np.linalg.norm(tip) < 0.02 * L
    # tip rotation is a full turn: quaternion -1 (w = -1) or 1
    assert abs(abs(sim.rotations[n, 0]) - 1.0) < 1e-3
    res = sim.element_results()
    np.testing.assert_allclose(res["bending_moment_Nm"], M, rtol=1e-2)


def test_rotation_of_whole_beam_is_strain_free():
    """Rigid rotation by a large angle produces no strain energy (objectivity)."""
    n = 6
    s = straight(n)
    sim = Simulation(s)
    th = 2.0
    c, sn = math.cos(th), math.sin(th)
    Rm = np.array([[c, 0, sn], [0, 1, 0], [-sn, 0, c]])
    sim.x[:] = s.x0 @ Rm.T
    sim.rotations[:] = [math.cos(th / 2), 0, math.sin(th / 2), 0]
    f, m = sim.internal_forces()
    assert np.abs(f).max() < 1e-9 * section()[0] * 1e-6
    assert np.abs(m).max() < 1e-9 * section()[1] / 1e-5 * 1e-6


def test_mass_scaling_and_target_dt_report_added_mass():
    s = straight(10)
    base = Simulation(s)
    scaled = Simulation(s, mass_scaling=100.0)
    assert scaled.dt == pytest.approx(10 * base.dt, rel=1e-9)
    assert scaled.energies()["added_mass_pct"] == pytest.approx(9900.0)
    tgt = Simulation(s, target_dt_s=3 * base.dt)
    assert tgt.dt == pytest.approx(3 * base.dt, rel=1e-6)
    assert tgt.added_mass_pct == pytest.approx(800.0, rel=1e-6)


def test_parallel_kernels_match_serial():
    s = straight(30)
    res = []
    for par in (False, True):
        sim = Simulation(s, bcs=[FixedNodes([0])], parallel=par)
        sim.v[:, 0] = 0.05 * s.x0[:, 2] / 1e-4
        sim.run(2e-7)
        res.append(sim.x.copy())
    np.testing.assert_allclose(res[0], res[1], rtol=0, atol=1e-18)


def test_independent_fibres_run_in_parallel_parts_like_serial():
    # 3 fibres of 150 elements (pieces cross the 128-element blocks), loads on each fibre:
    # the parallel path runs each fibre for whole blocks of steps; same arithmetic as serial
    from solver.elements import independent_parts

    nf, ne = 3, 150
    x = np.zeros((nf, ne + 1, 3))
    x[:, :, 0] = np.arange(nf)[:, None] * 2e-5
    x[:, :, 2] = np.linspace(0.0, 2e-3, ne + 1)[None, :]
    base = (np.arange(nf) * (ne + 1))[:, None]
    e0 = (base + np.arange(ne)[None, :]).ravel()
    s = BeamSystem.from_arrays(x.reshape(-1, 3), np.c_[e0, e0 + 1], R, MAT)
    part_e, part_n = independent_parts(s.elements, s.n_nodes, 8)
    np.testing.assert_array_equal(part_e, [0, 150, 300, 450])
    np.testing.assert_array_equal(part_n, [0, 151, 302, 453])
    ends = np.r_[base.ravel(), base.ravel() + ne]
    res = []
    for par in (False, True):
        sim = Simulation(s, bcs=[FixedNodes(ends), NodalLoad(base.ravel() + ne // 2, force_N=(1e-3, 0, 0),
                                                             amplitude=SmoothRamp.unit(1e-7))],
                         parallel=par, damping_per_s=1e4)
        assert (sim._parts is not None) == par
        sim.omega[:, 1] = 1e3
        sim.step(300)
        res.append((sim.x.copy(), sim.rotations.copy(), sim.energies()))
    np.testing.assert_array_equal(res[0][0], res[1][0])
    np.testing.assert_array_equal(res[0][1], res[1][1])
    for k in ("kinetic_J", "internal_J", "damping_J", "external_work_J"):
        assert res[1][2][k] == pytest.approx(res[0][2][k], rel=1e-12, abs=0)
    assert res[0][2]["external_work_J"] > 0 and res[0][2]["energy_balance_error"] < 1e-4


def test_bad_input_messages():
    s = straight(4)
    with pytest.raises(InputError, match="share node"):
        Simulation(s, bcs=[FixedNodes([0, 1]), ReferencePoint([1, 2], fixed=True)])
    with pytest.raises(InputError, match="dt_safety"):
        Simulation(s, dt_safety=2.0)
    with pytest.raises(InputError, match="refers to node"):
        Simulation(s, bcs=[FixedNodes([7])])


def test_history_only_what_is_asked():
    s = straight(4)
    top = ReferencePoint([4], displacement=SmoothRamp(vector_m=(0, 0, 1e-8), duration_s=1e-7))
    sim = Simulation(s, bcs=[FixedNodes([0]), top])
    h = sim.run(1e-7, n_records=3, history=["reactions"])
    assert set(h) == {"time_s", "bc0_force_N", "bc0_moment_Nm", "bc1_force_N", "bc1_moment_Nm"}
    assert h["bc1_force_N"].shape == (4, 3)  # the start and 3 records
    with pytest.raises(InputError, match="unknown history group"):
        sim.run(2e-7, history=["stress"])


def test_checkpoint_resume_reproduces_the_run():
    s = straight(6)
    mk = lambda: Simulation(s, bcs=[FixedNodes([0]), ReferencePoint(  # noqa: E731
        [6], displacement=SmoothRamp(vector_m=(1e-7, 0, 1e-7), duration_s=1e-6))], quasi_static=True)
    a = mk()
    a.run(5e-7)
    state = a.get_state()
    a.run(1e-6)
    b = mk()
    b.set_state(state)
    b.run(1e-6)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.energies()["mean_out_of_balance"] == b.energies()["mean_out_of_balance"]


def test_default_threads_only_for_independent_fibres():
    # the default runs threads where bench_solver measured them to pay: independent fibres
    # from PARALLEL_MIN_ELEMENTS elements; coupled systems (a reference point) stay serial
    from solver.integrate import PARALLEL_MIN_ELEMENTS

    nf = 4
    ne = PARALLEL_MIN_ELEMENTS // nf
    x = np.zeros((nf, ne + 1, 3))
    x[:, :, 0] = np.arange(nf)[:, None] * 2e-5
    x[:, :, 2] = np.linspace(0.0, ne * 1.5e-5, ne + 1)[None, :]
    base = (np.arange(nf) * (ne + 1))[:, None]
    e0 = (base + np.arange(ne)[None, :]).ravel()
    s = BeamSystem.from_arrays(x.reshape(-1, 3), np.c_[e0, e0 + 1], R, MAT)
    assert s.n_elements >= PARALLEL_MIN_ELEMENTS
    free = Simulation(s, bcs=[FixedNodes(base.ravel())])
    assert free._par and free._parts is not None
    coupled = Simulation(s, bcs=[ReferencePoint(base.ravel(), fixed=True)])
    assert not coupled._par
    small = straight(30)
    assert not Simulation(small, bcs=[FixedNodes([0])])._par


def test_beams_take_the_threads_of_a_threaded_contact_and_give_the_serial_run():
    # a coupled model whose contact runs on numba threads runs its beams on them too (the 3 mm
    # ring-spun yarn to 30 %: 7-9 % less wall); the trajectory is the same bit for bit
    from solver.contact import BeamContact
    from solver.integrate import PARALLEL_MIN_ELEMENTS

    nf = 4
    ne = PARALLEL_MIN_ELEMENTS // nf
    x = np.zeros((nf, ne + 1, 3))
    x[:, :, 0] = np.arange(nf)[:, None] * 1.9 * R  # neighbours overlap by 0.1 R
    x[:, :, 2] = np.linspace(0.0, ne * 1.5e-5, ne + 1)[None, :]
    base = (np.arange(nf) * (ne + 1))[:, None]
    e0 = (base + np.arange(ne)[None, :]).ravel()
    s = BeamSystem.from_arrays(x.reshape(-1, 3), np.c_[e0, e0 + 1], R, MAT)
    runs = []
    for threads in (True, False):  # the beams follow the contact (parallel=None)
        c = BeamContact(friction=0.3, parallel=threads)
        sim = Simulation(s, bcs=[ReferencePoint(base.ravel(), fixed=True)], providers=[c])
        assert c.uses_threads == threads and sim._par == threads
        sim.step(20)
        runs.append(sim.x.copy())
    assert np.abs(runs[0] - s.x0).max() > 1e-3 * R  # (the overclosures pushed the fibres apart)
    np.testing.assert_array_equal(runs[0], runs[1])
    c = BeamContact(friction=0.3, parallel=True)  # an explicit parallel=False keeps them serial
    assert not Simulation(s, bcs=[ReferencePoint(base.ravel(), fixed=True)], providers=[c], parallel=False)._par


def _quat_exp(w):
    """Unit quaternion (w, x, y, z) of the rotation vector w."""
    th = float(np.linalg.norm(w))
    if th == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.r_[math.cos(th / 2), math.sin(th / 2) * np.asarray(w) / th]


def _quat_mul(a, b):
    aw, av, bw, bv = a[0], a[1:], b[0], b[1:]
    return np.r_[aw * bw - av @ bv, aw * bv + bw * av + np.cross(av, bv)]


def test_element_forces_and_moments_are_the_derivatives_of_its_energy():
    # one element stretched 20 %, sheared, bent and twisted (rotations of ~0.3 rad at the ends):
    # the nodal forces are -dU/dx and the moments -dU/dtheta (spatial rotation increments),
    # checked by central differences; and a tilted section keeps the chord's stretch as its axial
    # strain (no shedding of tension into shear: the tensile limit of Simo–Reissner strains)
    from solver._kernels.beam import _beam_forces, element_constants
    from solver.elements import reference_frames, section_stiffness

    s = straight(1, length=15e-6)
    lam0 = reference_frames(s.x0, s.elements)
    cg, ck = section_stiffness(s)
    C = element_constants(lam0, cg, ck, s.rest_length_m)
    rng = np.random.default_rng(3)
    x = s.x0.copy()
    x[1] = [1.5e-6, -0.8e-6, 18e-6]
    q = np.array([_quat_exp(rng.normal(0, 0.3, 3)), _quat_exp(rng.normal(0, 0.3, 3))])

    def evaluate(x, q):
        fe, me = np.zeros((1, 2, 3)), np.zeros((1, 2, 3))
        nloc, mloc, ue = np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1)
        _beam_forces(np.ascontiguousarray(x), np.ascontiguousarray(q), s.elements, C, fe, me, nloc, mloc, ue)
        return fe[0], me[0], nloc[0], float(ue[0])

    f, m, nloc, u = evaluate(x, q)
    h_x, h_t = 1e-11, 1e-7
    scale_f, scale_m = np.abs(f).max(), np.abs(m).max()
    for node in range(2):
        for k in range(3):
            dx = np.zeros_like(x)
            dx[node, k] = h_x
            du = (evaluate(x + dx, q)[3] - evaluate(x - dx, q)[3]) / (2 * h_x)
            assert -du == pytest.approx(f[node, k], abs=1e-6 * scale_f)
            w = np.zeros(3)
            w[k] = h_t
            qp, qm = q.copy(), q.copy()
            qp[node] = _quat_mul(_quat_exp(w), q[node])
            qm[node] = _quat_mul(_quat_exp(-w), q[node])
            du = (evaluate(x, qp)[3] - evaluate(x, qm)[3]) / (2 * h_t)
            assert -du == pytest.approx(m[node, k], abs=1e-6 * scale_m)
    assert nloc[2] == pytest.approx(cg[0, 2] * (np.linalg.norm(x[1] - x[0]) / 15e-6 - 1.0), rel=1e-12)
