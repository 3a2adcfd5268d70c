"""Stability suite: each hard case either runs within its stated error or stops cleanly with the
right diagnosis (never garbage). Quick: tiny systems, a few thousand steps each."""

import math

import numpy as np
import pytest

from solver import (BeamSystem, FixedNodes, Material, NodalLoad, ReferencePoint, Simulation,
                    SmoothRamp, SolverInstability)

R = 5e-6
MAT = Material.pet()
EA = MAT.E1_Pa * math.pi * R**2
EI = MAT.E1_Pa * 0.25 * math.pi * R**4


def straight(n, length, mat=MAT):
    x = np.zeros((n + 1, 3))
    x[:, 2] = np.linspace(0.0, length, n + 1)
    return BeamSystem.from_arrays(x, np.c_[np.arange(n), np.arange(1, n + 1)], R, mat)


def tension(n, length, strain, duration_s, mat=MAT, kind="smoothstep", **kw):
    s = straight(n, length, mat)
    top = ReferencePoint([n], displacement=SmoothRamp(vector_m=(0, 0, strain * length), duration_s=duration_s,
                                                      kind=kind))
    return top, Simulation(s, bcs=[FixedNodes([0]), top], **kw)


def assert_history_sane(h):
    for k, v in h.items():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            assert np.all(np.isfinite(v)), k


def test_stiff_material_E_times_1000_adapts_dt():
    mat = MAT.scaled(E1_Pa=1000.0, G12_Pa=1000.0)
    top, sim = tension(10, 1e-4, 1e-3, 2e-7, mat=mat, quasi_static=True)
    sim.run(6e-7)
    assert sim.reaction(top)[0][2] == pytest.approx(1000 * EA * 1e-3, rel=1e-4)
    assert sim.dt < Simulation(straight(10, 1e-4)).dt / 30  # sqrt(1000) = 31.6


def test_stiff_material_with_forced_dt_stops_with_dt_diagnosis():
    dt_soft = Simulation(straight(10, 1e-4)).dt
    mat = MAT.scaled(E1_Pa=1000.0, G12_Pa=1000.0)
    top, sim = tension(10, 1e-4, 1e-3, 2e-6, mat=mat, dt_s=dt_soft)
    with pytest.raises(SolverInstability, match=r"time step too large for element \d+") as ei:
        sim.run(6e-6, n_records=4)
    exc = ei.value
    assert exc.suggested_dt_s < dt_soft / 30
    assert not sim.complete and sim.stop_reason == exc.diagnosis and exc.complete is False
    assert_history_sane(exc.history)
    # the suggested step works
    top, sim = tension(10, 1e-4, 1e-3, 2e-7, mat=mat, dt_s=exc.suggested_dt_s, quasi_static=True)
    sim.run(6e-7)
    assert sim.reaction(top)[0][2] == pytest.approx(1000 * EA * 1e-3, rel=1e-4)


def test_very_short_elements_half_diameter():
    n = 40  # element length = r = 0.5 d
    top, sim = tension(n, n * R, 1e-3, 2e-6, quasi_static=True)
    sim.run(6e-6)
    assert sim.reaction(top)[0][2] == pytest.approx(EA * 1e-3, rel=1e-4)
    # bending with short elements: Timoshenko cantilever within 0.5 %
    s = straight(n, n * R)
    L = n * R
    kGA = MAT.shear_correction * MAT.G12_Pa * math.pi * R**2
    P = 1e-4 * EI / L**2
    sim = Simulation(s, bcs=[FixedNodes([0]), NodalLoad([n], force_N=(P, 0, 0), amplitude=SmoothRamp.unit(5e-6))],
                     quasi_static=True)
    sim.run(1e-4)
    assert sim.x[n, 0] == pytest.approx(P * L**3 / (3 * EI) + P * L / kGA, rel=5e-3)


def _study_tension(ms, **kw):
    """100 mm/min to 30 % strain on a 1 mm fibre with 15 um elements (the study's loading)."""
    L, n, rate, strain = 1e-3, 67, 100e-3 / 60, 0.3
    top, sim = tension(n, L, strain, strain * L / rate, mass_scaling=ms, kind="rate", quasi_static=True, **kw)
    return sim, strain * L / rate


def _interior_force_errors(h, length=1e-3):
    eps = h["bc1_displacement_m"][:, 2] / length
    err = h["bc1_force_N"][:, 2] / (EA * eps[:, None].ravel() + 1e-300) - 1.0
    return err[2:-1]  # after the smooth start, before the abrupt stop at the end


def test_study_mass_scaling_1e9_runs_quasi_static():
    sim, t_end = _study_tension(1e9)
    h = sim.run(t_end, n_records=5)
    assert sim.complete
    assert np.abs(_interior_force_errors(h)).max() < 0.01
    assert sim.energies()["mean_out_of_balance"] < 0.05


def test_mass_scaling_too_high_is_diagnosed_and_the_suggestion_works():
    sim, t_end = _study_tension(1e11, max_out_of_balance=0.05)
    with pytest.raises(SolverInstability, match="mass scaling too high for a quasi-static claim") as ei:
        sim.run(t_end, n_records=5)
    assert_history_sane(ei.value.history)
    assert not sim.complete
    ms = float(ei.value.diagnosis.split("mass scaling <= ")[1].split()[0])
    assert 1e6 < ms < 1e10
    sim, t_end = _study_tension(ms, max_out_of_balance=0.05)
    h = sim.run(t_end, n_records=5)
    assert sim.complete
    assert np.abs(_interior_force_errors(h)).max() < 0.01


def test_large_strain_30_percent():
    top, sim = tension(10, 1e-4, 0.3, 2e-6, quasi_static=True)
    h = sim.run(6e-6, n_records=6)
    # the beam's axial law is linear in the stretch: N = EA (|x'| - 1)
    assert sim.reaction(top)[0][2] == pytest.approx(EA * 0.3, rel=1e-6)
    assert h["energy_balance_error"].max() < 1e-6


def test_large_rotation_beam_rolled_into_full_circle():
    n, L = 24, 2e-4
    s = straight(n, L)
    M = 2 * math.pi * EI / L
    sim = Simulation(s, bcs=[FixedNodes([0]), NodalLoad([n], moment_Nm=(0, M, 0), amplitude=SmoothRamp.unit(2e-5))],
                     quasi_static=True, max_kinetic_ratio=10.0)
    h = sim.run(1.2e-4, n_records=6)
    assert np.linalg.norm(sim.x[n]) < 0.02 * L  # tip back at the root
    centre = np.array([L / (2 * math.pi), 0, 0])  # circle of radius L / 2 pi (bending about +y)
    rad = np.linalg.norm(sim.x - centre, axis=1)
    np.testing.assert_allclose(rad, L / (2 * math.pi), rtol=1e-2)  # polygon of 24 chords
    assert h["energy_balance_error"].max() < 1e-3


def test_near_zero_damping_dynamic_run_conserves_energy():
    top, sim = tension(10, 1e-4, 1e-3, 2e-8, damping_per_s=1.0)  # sudden pull, then free ringing
    h = sim.run(2e-5, n_records=10)  # ~5600 steps, ~200 periods of the axial mode
    assert h["kinetic_J"][-1] > 0.05 * h["internal_J"][-1]  # still ringing
    assert h["energy_balance_error"].max() < 1e-4
    assert 0 <= h["damping_J"][-1] < 1e-3 * h["external_work_J"][-1]


def test_near_zero_damping_quasi_static_claim_is_refused():
    top, sim = tension(10, 1e-4, 1e-3, 2e-8, quasi_static=True, damping_per_s=1.0)
    with pytest.raises(SolverInstability, match="damping too low for a quasi-static claim"):
        sim.run(2e-5, n_records=10)


class Spring:
    """A penalty spring tying node ``node`` to its start (a stand-in for contact)."""

    name = "spring"

    def __init__(self, node, k_N_m, gain_per_s=0.0):
        self.node, self.k, self.gain = node, k_N_m, gain_per_s
        self.e = 0.0

    def prepare(self, system, node_mass_kg):
        self.x0 = system.x0[self.node].copy()
        self.mass = float(node_mass_kg[self.node])
        self.all_mass = node_mass_kg

    def add_forces(self, t, dt, x, v, f, m):
        d = x[self.node] - self.x0
        f[self.node] -= self.k * d
        with np.errstate(over="ignore"):  # (the runs meant to blow up reach inf here before the stop)
            self.e = 0.5 * self.k * float(d @ d)
        if self.gain:  # negative damping: injects energy it does not report
            f += self.gain * self.all_mass[:, None] * v

    def stable_dt(self):
        return 2.0 * math.sqrt(self.mass / self.k)

    def energies(self):
        return {"spring_J": self.e}

    def outputs(self):
        return {}

    def get_state(self):
        return {}

    def set_state(self, d):
        pass


def test_stiff_penalty_is_named():
    s = straight(10, 1e-4)
    dt = Simulation(s).dt
    m = float(s.node_mass_kg[5])
    spring = Spring(5, k_N_m=m * (2.0 / (0.2 * dt)) ** 2)  # its stable step is dt / 5
    sim = Simulation(s, bcs=[FixedNodes([0])], providers=[spring], dt_s=dt)
    sim.v[:, 0] = 0.05
    with pytest.raises(SolverInstability, match="penalty too stiff in provider 'spring'") as ei:
        sim.run(2e-6)
    assert ei.value.suggested_dt_s < 0.2 * dt
    # automatic dt takes the provider into account and runs
    sim = Simulation(s, bcs=[FixedNodes([0])], providers=[spring])
    sim.v[:, 0] = 0.05
    h = sim.run(2e-7, n_records=4)
    assert h["energy_balance_error"].max() < 1e-3


def test_runaway_kinetic_energy_stops():
    s = straight(10, 1e-4)
    sim = Simulation(s, bcs=[FixedNodes([0])], providers=[Spring(5, 1e-9, gain_per_s=5e6)])
    sim.v[:, 0] = 0.01
    with pytest.raises(SolverInstability, match="energy balance error|kinetic energy .* runs away") as ei:
        sim.run(5e-6, n_records=10)
    assert "a provider or a boundary condition may inject energy" in ei.value.diagnosis
    assert_history_sane(ei.value.history)


class _Push:
    """A provider that pushes every node along x with a constant force and books its work
    as a negative ``_motion_J`` entry (the convention of moving walls and the shear frame)."""

    name = "push"

    def __init__(self, force_N):
        self.force_N = force_N
        self._work = 0.0
        self._x_prev = None

    def prepare(self, system, node_mass_kg):
        self._x_prev = None

    def add_forces(self, t, dt, x, v, f, m):
        if self._x_prev is not None:  # work of the force over the last step
            self._work += self.force_N * float(np.sum(x[:, 0] - self._x_prev[:, 0]))
        self._x_prev = x.copy()
        f[:, 0] += self.force_N

    def stable_dt(self):
        return math.inf

    def energies(self):
        return {"push_motion_J": -self._work}

    def outputs(self):
        return {}

    def get_state(self):
        return {"work": self._work}

    def set_state(self, d):
        self._work = d["work"]


def test_energy_put_in_by_a_provider_is_not_a_kinetic_runaway():
    # a free fibre pushed by a provider: all the supplied work becomes kinetic energy. The
    # runaway check must count the provider's work as supplied (it once counted only the work of
    # reference points and loads, and stopped such runs: a shear frame driving an SVE fast)
    s = straight(10, 1.5e-4)
    sim = Simulation(s, providers=[_Push(1e-6)], check_every=20)
    sim.run(400 * sim.dt)
    e = sim.energies()
    assert e["kinetic_J"] > 1e3 * max(e["internal_J"], 1e-300)
    assert e["kinetic_J"] == pytest.approx(-e["push_motion_J"], rel=0.05)
    assert e["energy_balance_error"] < 0.05


@pytest.mark.parametrize("omega_dt, warns", [(1.0, False), (1.7, True)])
def test_step_to_step_chatter_is_measured_and_warned(omega_dt, warns, caplog):
    # a stiff spring at one node rings at omega dt: the leap-frog puts sin²(ω̃ dt / 2) of its
    # kinetic energy into the part that alternates from step to step (0.25 at ω dt = 1,
    # 0.72 at 1.7, with sin(ω̃ dt / 2) = ω dt / 2); stable either way, and the balance closes
    s = straight(10, 1e-4)
    dt = 0.5 * Simulation(s).dt
    m = float(s.node_mass_kg[5])
    sim = Simulation(s, bcs=[FixedNodes([0])], providers=[Spring(5, k_N_m=m * (omega_dt / dt) ** 2)], dt_s=dt,
                     check_every=20)
    sim.v[5, 0] = 0.05
    with caplog.at_level("WARNING", logger="solver.integrate"):
        h = sim.run(400 * dt, n_records=4)
    expected = (omega_dt / 2) ** 2
    assert sim.max_high_frequency_share == pytest.approx(expected, abs=0.15)
    assert ("alternates from step to step" in caplog.text) is warns
    assert h["energy_balance_error"].max() < 1e-9
    # a checkpoint keeps the running share
    sim2 = Simulation(s, bcs=[FixedNodes([0])], providers=[Spring(5, k_N_m=m * (omega_dt / dt) ** 2)], dt_s=dt,
                      check_every=20)
    sim2.set_state(sim.get_state())
    assert sim2.max_high_frequency_share == sim.max_high_frequency_share


def test_smooth_runs_have_no_high_frequency_share():
    top, sim = tension(10, 1e-4, 1e-3, 2e-6, quasi_static=True)
    sim.run(3e-6, n_records=4)
    assert sim.max_high_frequency_share < 0.05
    top, sim = tension(10, 1e-4, 1e-3, 2e-8, damping_per_s=1.0)  # sudden pull, free ringing
    sim.run(2e-5, n_records=4)
    assert sim.max_high_frequency_share < 0.3


def test_wavy_fibre_carries_tension_past_the_simo_reissner_limit():
    # Simo–Reissner strains (axial = D3 . d / L0 - 1) let a stretched section tilt to shed axial
    # strain: a slightly wavy PET fibre then carried at most EA κGA / (EA − κGA) = 0.12 EA and
    # collapsed in shear near 28 % (Haringx). With the chord's stretch as axial strain it carries
    # N = EA ε on to 40 % (solver/_kernels/beam.py)
    n, length = 20, 3e-4
    x = np.zeros((n + 1, 3))
    x[:, 2] = np.linspace(0.0, length, n + 1)
    x[1:-1, :2] += np.random.default_rng(0).normal(0.0, 0.3e-6, (n - 1, 2))
    s = BeamSystem.from_arrays(x, np.c_[np.arange(n), np.arange(1, n + 1)], R, MAT)
    top = ReferencePoint([n], displacement=SmoothRamp(vector_m=(0, 0, 0.4 * length), duration_s=2e-5))
    sim = Simulation(s, bcs=[ReferencePoint([0], fixed=True), top], quasi_static=True)
    ga = MAT.shear_correction * MAT.G12_Pa * math.pi * R**2
    h = sim.run(2.4e-5, n_records=6)
    assert sim.complete and h["energy_balance_error"].max() < 1e-3
    assert sim.reaction(top)[0][2] == pytest.approx(0.4 * EA, rel=0.02)  # 3.7x the old limit
    assert 0.4 * EA > 3 * EA * ga / (EA - ga)


class _DtError:
    """A stand-in for the energy a dense contact's chatter creates: books a store growing as
    ``c (dt / dt0)^4 (t / T)^2`` per unit time that no force did work for (the measured chatter
    energy goes as dt^4)."""

    name = "dterr"

    def __init__(self, c_J, dt0_s, T_s):
        self.c, self.dt0, self.T, self.e = c_J, dt0_s, T_s, 0.0

    def prepare(self, system, node_mass_kg):
        pass

    def add_forces(self, t, dt, x, v, f, m):
        self.e += self.c * (dt / self.dt0) ** 4 * (t / self.T) ** 2 * dt / self.T

    def stable_dt(self):
        return math.inf

    def energies(self):
        return {"dterr_J": self.e}

    def outputs(self):
        return {}

    def get_state(self):
        return {"e": self.e}

    def set_state(self, d):
        self.e = d["e"]


def test_energy_guard_lowers_the_step_so_a_long_run_finishes_within_tolerance(caplog):
    T = 2e-6
    dt0 = tension(10, 1e-4, 1e-2, T, kind="rate")[1].dt

    def run(guard):
        top, sim = tension(10, 1e-4, 1e-2, T, kind="rate", providers=[_DtError(6e-10, dt0, T)], check_every=5,
                           energy_guard=guard)
        return sim

    sim = run(False)  # unguarded: warned of the projection, then stopped on the energy check
    with caplog.at_level("WARNING", logger="solver.integrate"):
        with pytest.raises(SolverInstability, match="energy balance error"):
            sim.run(T, n_records=4)
    assert "projected to reach" in caplog.text and "would stop early" in caplog.text
    assert sim.dt_safety_reductions == 0 and sim.dt_safety == 0.8
    caplog.clear()
    sim = run(True)
    with caplog.at_level("WARNING", logger="solver.integrate"):
        h = sim.run(T, n_records=4)
    assert "energy guard" in caplog.text
    assert sim.dt_safety_reductions >= 1
    assert 0.4 <= sim.dt_safety < 0.8  # (the floor: half the first value)
    assert h["energy_balance_error"][-1] < 0.6 * sim.energy_tolerance
    assert sim.projected_energy_balance_error == pytest.approx(h["energy_balance_error"][-1], rel=0.05)
    # a checkpoint keeps the lowered step
    top, sim2 = tension(10, 1e-4, 1e-2, T, kind="rate", providers=[_DtError(6e-10, dt0, T)], check_every=5,
                        energy_guard=True)
    sim2.set_state(sim.get_state())
    assert (sim2.dt_safety, sim2.dt_safety_reductions) == (sim.dt_safety, sim.dt_safety_reductions)


def test_energy_guard_leaves_a_clean_run_alone():
    top, sim = tension(10, 1e-4, 1e-2, 2e-6, kind="rate", check_every=5, energy_guard=True)
    h = sim.run(2e-6, n_records=4)
    assert sim.dt_safety_reductions == 0 and sim.dt_safety == 0.8
    assert sim.projected_energy_balance_error < 1e-3
    assert h["energy_balance_error"][-1] < 1e-3
