"""Beam verification cases against closed forms (see :mod:`solver.verify` for the interface).

Every case runs a refinement sequence (element count doubling) and returns one result dict
per run; ``quick`` keeps the two cheapest levels. Sections are circular (r = 5 um), the
material PET (REFERENCE.md), SI units.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..bc import FixedNodes, NodalLoad, ReferencePoint, SmoothRamp
from ..integrate import Simulation
from ..material import Material
from ..system import BeamSystem

__all__ = ["CASES", "elastica_tip", "helix_compliance", "undulated_compliance"]

R = 5e-6
MAT = Material.pet()
#: the static cases are judged on their settled result, not on the loading path: loose KE/U limit
QS_KE = 10.0


def _sec(mat=MAT, r=R):
    A = math.pi * r * r
    I = 0.25 * math.pi * r**4
    return dict(EA=mat.E1_Pa * A, EI=mat.E1_Pa * I, GJ=mat.G12_Pa * 2 * I, kGA=mat.shear_correction * mat.G12_Pa * A)


def _chain(x) -> BeamSystem:
    n = len(x) - 1
    return BeamSystem.from_arrays(x, np.c_[np.arange(n), np.arange(1, n + 1)], R, MAT)


def _straight(n, length):
    x = np.zeros((n + 1, 3))
    x[:, 2] = np.linspace(0.0, length, n + 1)
    return _chain(x)


def _row(case, n, sim, value, exact, tol, t0, **extra):
    err = abs(value - exact) / abs(exact)
    d = {"case": case, "error": float(err), "tolerance": tol, "run_time_s": time.perf_counter() - t0,
         "passed": bool(err <= tol), "n_elements": int(n), "dt_s": float(sim.dt),
         "mass_scaling": float(sim._ms_e.max()), "value": float(value), "exact": float(exact),
         "n_steps": int(sim.n_steps)}
    d.update(extra)
    return d


def _settle(sim, t_load, probe, rtol=1e-7, max_chunks=60):
    """Run quasi-statically past the load ramp until ``probe(sim)`` changes by < rtol per chunk."""
    sim.run(t_load)
    prev = probe(sim)
    for _ in range(max_chunks):
        sim.run(sim.t + 0.5 * t_load)
        cur = probe(sim)
        if abs(cur - prev) <= rtol * max(abs(cur), 1e-300):
            return cur
        prev = cur
    return prev


def _levels(quick, full, quick_slice=slice(0, 2)):
    return full[quick_slice] if quick else full


# --------------------------------------------------------------------------- bar-wave
def bar_wave(quick: bool) -> list[dict]:
    """Fixed-free bar vibrating in its first axial mode: period 4 L / c (c = sqrt(E1 / rho))."""
    out = []
    L = 1e-4
    c = MAT.wave_speed_m_s
    omega = 0.5 * math.pi * c / L
    for n in _levels(quick, [10, 20, 40, 80]):
        t0 = time.perf_counter()
        s = _straight(n, L)
        sim = Simulation(s, bcs=[FixedNodes([0])], check_every=50)
        z = s.x0[:, 2]
        sim.v[:, 2] = 1e-2 * np.sin(0.5 * math.pi * z / L)
        T = 2 * math.pi / omega
        sim.run(0.45 * T)
        u_prev, t_prev = sim.x[n, 2] - L, sim.t
        while True:  # first zero crossing of the tip displacement (+ to -) is at T / 2
            sim.step(1)
            u = sim.x[n, 2] - L
            if u <= 0.0:
                break
            u_prev, t_prev = u, sim.t
        t_cross = t_prev + (sim.t - t_prev) * u_prev / (u_prev - u)
        out.append(_row("bar-wave", n, sim, 2 * L / t_cross, c, 5e-3, t0,
                        note="wave speed from the mode-1 period (lumped mass: O(h^2) low)"))
    return out


# --------------------------------------------------------------------------- bar-tension
def bar_tension(quick: bool) -> list[dict]:
    """Static tension through reference points: E1 recovered from the reaction (0.1 %)."""
    out = []
    L, eps = 1e-4, 1e-3
    for n in _levels(quick, [4, 10, 20]):
        t0 = time.perf_counter()
        s = _straight(n, L)
        top = ReferencePoint([n], displacement=SmoothRamp(vector_m=(0, 0, eps * L), duration_s=2e-6))
        sim = Simulation(s, bcs=[FixedNodes([0]), top], quasi_static=True, max_kinetic_ratio=QS_KE)
        F = _settle(sim, 3e-6, lambda sm: sm.reaction(top)[0][2])
        E = F * L / (eps * L * math.pi * R**2)
        out.append(_row("bar-tension", n, sim, E, MAT.E1_Pa, 1e-3, t0))
    return out


# --------------------------------------------------------------------------- cantilever-small
def cantilever_small(quick: bool) -> list[dict]:
    """Slender cantilever (L = 100 r) under a small tip load: Euler-Bernoulli P L^3 / 3 EI.

    The beam is a Timoshenko beam: its shear compliance P L / kGA (0.07 % here) is part of
    the reported error, which therefore levels off at that value.
    """
    sec = _sec()
    L = 100 * R
    P = 1e-4 * 3 * sec["EI"] / L**2
    exact = P * L**3 / (3 * sec["EI"])
    return _cantilever("cantilever-small", quick, L, P, 1e-4, 1.5e-4, exact, 5e-3,
                       f"shear part P L/kGA = {P * L / sec['kGA'] / exact:.2%} of EB")


def _cantilever(case, quick, L, P, t_ramp, t_settle, exact, tol, note):
    """Clamped cantilever of ``L`` [m] with a transverse tip load ``P`` [N] ramped over ``t_ramp``
    [s], settled quasi-statically; one row per refinement level: tip deflection against ``exact``."""
    out = []
    for n in _levels(quick, [5, 10, 20, 40]):
        t0 = time.perf_counter()
        s = _straight(n, L)
        sim = Simulation(s, bcs=[FixedNodes([0]), NodalLoad([n], force_N=(P, 0, 0),
                                                            amplitude=SmoothRamp.unit(t_ramp))], quasi_static=True, max_kinetic_ratio=QS_KE)
        d = _settle(sim, t_settle, lambda sm: sm.x[n, 0], rtol=1e-6)
        out.append(_row(case, n, sim, d, exact, tol, t0, note=note))
    return out


# --------------------------------------------------------------------------- cantilever-elastica
def elastica_tip(alpha: float) -> tuple[float, float]:
    """Tip deflection (transverse, axial shortening) / L of an inextensible cantilever under a dead
    transverse tip load with ``alpha = P L^2 / EI`` (elastica, by shooting on theta'(0))."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    def shoot(k0):
        sol = solve_ivp(lambda s, y: [y[1], -alpha * math.cos(y[0]), math.sin(y[0]), math.cos(y[0])],
                        (0.0, 1.0), [0.0, k0, 0.0, 0.0], rtol=1e-12, atol=1e-14)
        return sol.y[:, -1]

    k0 = brentq(lambda k: shoot(k)[1], 1e-9, alpha * 1.0000001 + 1e-9, xtol=1e-14)
    y = shoot(k0)
    return float(y[2]), float(1.0 - y[3])


def cantilever_elastica(quick: bool) -> list[dict]:
    """Large-deflection cantilever, P L^2 / EI = 3 (tip rotation ~ 62 deg): elastica tip deflection."""
    sec = _sec()
    L = 100 * R
    alpha = 3.0
    P = alpha * sec["EI"] / L**2
    exact = elastica_tip(alpha)[0] * L
    return _cantilever("cantilever-elastica", quick, L, P, 2e-4, 2.5e-4, exact, 1e-2,
                       f"PL^2/EI = {alpha:g}, exact tip x/L = {exact / L:.5f}")


# --------------------------------------------------------------------------- torsion
def torsion(quick: bool) -> list[dict]:
    """End torque on a clamped shaft: twist T L / GJ (J = 2 I, G = G12)."""
    out = []
    sec = _sec()
    L = 1e-4
    T = 0.02 * sec["GJ"] / L
    for n in _levels(quick, [4, 10, 20]):
        t0 = time.perf_counter()
        s = _straight(n, L)
        sim = Simulation(s, bcs=[FixedNodes([0]), NodalLoad([n], moment_Nm=(0, 0, T),
                                                            amplitude=SmoothRamp.unit(2e-6))], quasi_static=True, max_kinetic_ratio=QS_KE)
        ang = _settle(sim, 4e-6, lambda sm: 2 * math.atan2(sm.rotations[n, 3], sm.rotations[n, 0]))
        out.append(_row("torsion", n, sim, ang, T * L / sec["GJ"], 1e-3, t0))
    return out


# --------------------------------------------------------------------------- helical spring
def helix_compliance(R_coil: float, pitch: float, turns: float, sec: dict) -> float:
    """Axial compliance [m/N] of a helical spring loaded along its axis through radial end arms.

    Wire of length l = turns * sqrt((2 pi R)^2 + pitch^2), helix angle a (tan a = pitch / 2 pi R):
    torsion P R cos a, bending P R sin a, axial P sin a, shear P cos a (Kirchhoff-Timoshenko,
    thin wire), plus two straight radial arms of length R (bending P s, shear P).
    """
    circ = 2 * math.pi * R_coil
    ell = turns * math.hypot(circ, pitch)
    a = math.atan2(pitch, circ)
    ca, sa = math.cos(a), math.sin(a)
    helix = ell * (R_coil**2 * (ca**2 / sec["GJ"] + sa**2 / sec["EI"]) + sa**2 / sec["EA"] + ca**2 / sec["kGA"])
    arms = 2 * (R_coil**3 / (3 * sec["EI"]) + R_coil / sec["kGA"])
    return helix + arms


def helical_spring(quick: bool) -> list[dict]:
    """Helical spring (coil radius 6 r, pitch 4 r, 2 turns) with radial end arms, clamped at one
    arm, axial dead load at the other: axial stiffness vs thin-wire theory."""
    out = []
    sec = _sec()
    Rc, pitch, turns = 6 * R, 4 * R, 2.0
    exact_k = 1.0 / helix_compliance(Rc, pitch, turns, sec)
    for per_turn in _levels(quick, [12, 24, 48, 96, 192], slice(1, 3)):
        t0 = time.perf_counter()
        n_arm = max(2, per_turn // 6)
        nh = int(per_turn * turns)
        ph = np.linspace(0.0, 2 * math.pi * turns, nh + 1)
        helix = np.c_[Rc * np.cos(ph), Rc * np.sin(ph), pitch * ph / (2 * math.pi)]
        arm0 = np.c_[np.linspace(0, Rc, n_arm + 1)[:-1], np.zeros(n_arm), np.zeros(n_arm)]
        z1 = helix[-1, 2]
        e1 = helix[-1, :2] / Rc
        arm1 = np.c_[np.outer(np.linspace(Rc, 0, n_arm + 1)[1:], e1), np.full(n_arm, z1)]
        x = np.vstack([arm0, helix, arm1])
        s = _chain(x)
        nn = len(x) - 1
        P = 1e-3 * pitch * turns * exact_k
        # dead axial load on the free axis end (free to move sideways and to rotate), bottom clamped
        sim = Simulation(s, bcs=[FixedNodes([0]), NodalLoad([nn], force_N=(0, 0, P),
                                                             amplitude=SmoothRamp.unit(2e-5))], quasi_static=True, max_kinetic_ratio=QS_KE)
        d = _settle(sim, 3e-5, lambda sm: sm.x[nn, 2] - x[nn, 2], rtol=1e-6)
        out.append(_row("helical-spring", nh + 2 * n_arm, sim, P / d, exact_k, 1e-2, t0,
                        note=f"{per_turn} elements per turn"))
    return out


# --------------------------------------------------------------------------- undulated beam
def undulated_compliance(A: float, wavelength: float, sec: dict, *, shear: bool = True) -> dict:
    """Seed 001: (1/EA)_eq of a sinusoidal beam z = A sin(2 pi x / wavelength) pulled along x.

    With arc-length averages <.> over one wavelength and z measured from the line of action,
    (1/EA)_eq = <cos^2 a> / (EA <cos a>) + <z^2> / (EI <cos a>) [+ <sin^2 a> / (kGA <cos a>),
    the Timoshenko shear term the seed formula leaves out].
    """
    from scipy.integrate import quad

    k = 2 * math.pi / wavelength

    def avg(f):
        ds = lambda x: math.sqrt(1 + (A * k * math.cos(k * x)) ** 2)  # noqa: E731
        num = quad(lambda x: f(x) * ds(x), 0, wavelength, limit=200)[0]
        den = quad(ds, 0, wavelength, limit=200)[0]
        return num / den

    cos_a = lambda x: 1.0 / math.sqrt(1 + (A * k * math.cos(k * x)) ** 2)  # noqa: E731
    c1 = avg(cos_a)
    c2 = avg(lambda x: cos_a(x) ** 2)
    z2 = avg(lambda x: (A * math.sin(k * x)) ** 2)
    inv = c2 / (sec["EA"] * c1) + z2 / (sec["EI"] * c1)
    inv_sh = inv + (1 - c2) / (sec["kGA"] * c1)
    return {"EA_eq_seed": 1.0 / inv, "EA_eq_with_shear": 1.0 / inv_sh,
            "small_slope": sec["EA"] / (1 + 2 * (A / R) ** 2)}


def undulated_beam(quick: bool) -> list[dict]:
    """Sinusoidal beam (A = r, wavelength 60 r, 2 wavelengths), pinned ends, small axial stretch.

    ``error`` compares with the seed formula including the Timoshenko shear term (our beam
    has shear compliance; for PET E1/G12 = 8.3); ``seed_error`` is against the seed formula
    as printed (Euler-Bernoulli), ``small_slope_error`` against EA / (1 + 2 (A/r)^2).
    """
    out = []
    sec = _sec()
    A, lam, waves = R, 60 * R, 2
    ref = undulated_compliance(A, lam, sec)
    span = waves * lam
    for per_wave in _levels(quick, [12, 24, 48, 96, 192], slice(2, 4)):
        t0 = time.perf_counter()
        n = per_wave * waves
        xs = np.linspace(0.0, span, n + 1)
        x = np.c_[xs, np.zeros(n + 1), A * np.sin(2 * math.pi * xs / lam)]
        s = _chain(x)
        d = 1e-5 * span
        top = ReferencePoint([n], rotation="free", displacement=SmoothRamp(vector_m=(d, 0, 0), duration_s=2e-5))
        sim = Simulation(s, bcs=[FixedNodes([0], dofs="translation"), top], quasi_static=True, max_kinetic_ratio=QS_KE)
        F = _settle(sim, 3e-5, lambda sm: sm.reaction(top)[0][0], rtol=1e-6)
        EA_eq = F * span / d
        row = _row("undulated-beam", n, sim, EA_eq, ref["EA_eq_with_shear"], 1e-2, t0)
        row["seed_error"] = abs(EA_eq / ref["EA_eq_seed"] - 1)
        row["small_slope_error"] = abs(EA_eq / ref["small_slope"] - 1)
        row["EA_eq_over_EA"] = EA_eq / sec["EA"]
        row["note"] = (f"EA_eq/EA = {EA_eq / sec['EA']:.4f}; vs seed formula (no shear) "
                       f"{row['seed_error']:.2%}, vs 1/(1+2(A/r)^2) {row['small_slope_error']:.2%}")
        out.append(row)
    return out


CASES = {
    "bar-wave": bar_wave,
    "bar-tension": bar_tension,
    "cantilever-small": cantilever_small,
    "cantilever-elastica": cantilever_elastica,
    "torsion": torsion,
    "helical-spring": helical_spring,
    "undulated-beam": undulated_beam,
}
