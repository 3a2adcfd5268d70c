"""Side by side with PyElastica on the same problems: wall time to reach the same accuracy.

Problems (PET fibre r = 5 um, elements 3 r = 15 um long, one end clamped):
  * cantilever: 20 elements, transverse tip load (small deflection), damped to rest;
    error of the tip deflection against each code's own Timoshenko closed form
    (P L^3 / 3 EI + P L / (shear stiffness): ours kGA with Cowper's k, PyElastica 4/3 G A).
  * tension: 20 and 100 elements, axial end force (strain 1e-3); error of the end
    displacement against F L / EA.
Both codes damp with mass-proportional damping tuned to the lowest mode (PyElastica:
AnalyticalLinearDamper, uniform constant 2 omega_1; ours: either quasi_static=True, tuned from
the Rayleigh quotient, "auto", or the same c = 2 omega_1, "2w1"), ramp the load over the same
time, and are checked every 100 steps; the table gives wall time and steps until the error
first falls below ``--tol``. PyElastica runs in um-us-ng units (forces in uN) with position
Verlet at dt = 0.6 L_e / c with its physical rotary inertia ("rot1"; measured: 0.65 L_e / c is
stable on the cantilever, 0.7 is not), or with the bending rotary inertia doubled ("rot2", as
our default isotropic polar inertia) at dt = 0.8 L_e / c (0.95 stable, 1.0 not). Ours runs in
SI with its automatic stable step (safety 0.8; the axial limit L_e / c with the default rotary
inertia, the shear-rotation mode with the physical one, ``rotary_inertia_scaling=0.5``).
Each run is done once to compile / warm up, then in ``--repeat`` rounds that run every
variant in turn (short runs repeated, about ``--min-time`` seconds per variant in all); the
table gives the run with the least CPU time (the machine is shared: single runs of the small
problems vary by tens of percent, up to 2x under load).

Run: ``nice python benchmarks/bench_pyelastica.py [--tol 1e-3] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

R = 5e-6
LE = 15e-6


def closed_form(problem, n, mat, shear_stiffness):
    L = n * LE
    A = math.pi * R**2
    I = 0.25 * math.pi * R**4
    if problem == "cantilever":
        P = 1e-3 * 3 * mat.E1_Pa * I / L**2
        return P, P * L**3 / (3 * mat.E1_Pa * I) + P * L / shear_stiffness
    F = 1e-3 * mat.E1_Pa * A
    return F, F * L / (mat.E1_Pa * A)


def omega1(problem, n, mat):
    L = n * LE
    c = mat.wave_speed_m_s
    if problem == "cantilever":
        return 3.516 * c * (R / 2) / L**2
    return 0.5 * math.pi * c / L


def run_ours(problem, n, tol, t_ramp, t_max, damping="auto", rotary_inertia_scaling=1.0):
    """damping="auto": quasi-static mode (tuned from the Rayleigh quotient); "2w1": c = 2 omega_1."""
    from solver import BeamSystem, FixedNodes, Material, NodalLoad, Simulation, SmoothRamp

    mat = Material.pet()
    F, exact = closed_form(problem, n, mat, mat.shear_correction * mat.G12_Pa * math.pi * R**2)
    x = np.zeros((n + 1, 3))
    x[:, 2] = np.arange(n + 1) * LE
    s = BeamSystem.from_arrays(x, np.c_[np.arange(n), np.arange(1, n + 1)], R, mat)
    force = (F, 0, 0) if problem == "cantilever" else (0, 0, F)
    comp = 0 if problem == "cantilever" else 2
    damp = {"auto": 0.0, "2w1": 2.0 * omega1(problem, n, mat)}[damping]
    sim = Simulation(s, bcs=[FixedNodes([0]), NodalLoad([n], force_N=force, amplitude=SmoothRamp.unit(t_ramp))],
                     quasi_static=True, damping_per_s=damp, max_kinetic_ratio=10.0,
                     rotary_inertia_scaling=rotary_inertia_scaling)
    t0 = time.perf_counter()
    c0 = time.process_time()
    block = 100
    err = math.inf
    while sim.t < t_max:
        sim.step(block)
        err = abs((sim.x[n, comp] - x[n, comp]) / exact - 1.0)
        if sim.t > t_ramp and err < tol:
            break
    return time.perf_counter() - t0, sim.n_steps, err, sim.dt, time.process_time() - c0


def run_pyelastica(problem, n, tol, t_ramp, t_max, dt_factor=0.6, bending_inertia_scale=1.0):
    from elastica.boundary_conditions import OneEndFixedBC
    from elastica.dissipation import AnalyticalLinearDamper
    from elastica.external_forces import EndpointForces
    from elastica.modules import BaseSystemCollection, Constraints, Damping, Forcing
    from elastica.rod.cosserat_rod import CosseratRod
    from elastica.timestepper.symplectic_steppers import PositionVerlet

    from solver import Material

    mat = Material.pet()
    # um, us, ng units: force uN, stress MPa, density ng/um^3
    um = 1e6
    E = mat.E1_Pa * 1e-6
    G = mat.G12_Pa * 1e-6
    rho = mat.density_kg_m3 * 1e-6
    A = math.pi * R**2
    F_SI, exact_SI = closed_form(problem, n, mat, 4.0 / 3.0 * mat.G12_Pa * A)
    exact = exact_SI * um
    F = F_SI * 1e6

    class Sim(BaseSystemCollection, Constraints, Forcing, Damping):
        pass

    sim = Sim()
    L = n * LE * um
    rod = CosseratRod.straight_rod(n, np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), L,
                                   R * um, rho, youngs_modulus=E, shear_modulus=G)
    if bending_inertia_scale != 1.0:  # rotary-inertia scaling of the two bending axes (as ours)
        for k in (0, 1):
            rod.mass_second_moment_of_inertia[k, k, :] *= bending_inertia_scale
            rod.inv_mass_second_moment_of_inertia[k, k, :] /= bending_inertia_scale
    sim.append(rod)
    sim.constrain(rod).using(OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
    force = np.array([F, 0, 0]) if problem == "cantilever" else np.array([0, 0, F])
    sim.add_forcing_to(rod).using(EndpointForces, np.zeros(3), force, ramp_up_time=t_ramp * um)
    c = mat.wave_speed_m_s  # m/s = um/us
    dt = dt_factor * LE * um / c
    sim.dampen(rod).using(AnalyticalLinearDamper, uniform_damping_constant=2 * omega1(problem, n, mat) / um,
                          time_step=dt)
    sim.finalize()
    stepper = PositionVerlet()
    comp = 0 if problem == "cantilever" else 2
    x0 = rod.position_collection[comp, -1]
    t = 0.0
    steps = 0
    block = 100
    t0 = time.perf_counter()
    c0 = time.process_time()
    err = math.inf
    while t < t_max * um:
        for _ in range(block):
            t = stepper.step(sim, t, dt)
        steps += block
        u = rod.position_collection[comp, -1] - (0.0 if comp == 0 else x0)
        err = abs(u / exact - 1.0)
        if not np.isfinite(err):
            break
        if t > t_ramp * um and err < tol:
            break
    return time.perf_counter() - t0, steps, err, dt / um, time.process_time() - c0


#: (label, code, keyword arguments); "rot" = rotary inertia of the bending axes relative to the
#: physical rho I (ours: the default isotropic polar inertia rho 2I is 2x; 0.5 of it is physical).
VARIANTS = (
    ("ours-auto", "ours", dict(damping="auto")),
    ("ours-2w1", "ours", dict(damping="2w1")),
    ("ours-2w1-rot1", "ours", dict(damping="2w1", rotary_inertia_scaling=0.5)),
    ("PyE-rot1", "pyelastica", dict(dt_factor=0.6)),
    ("PyE-rot2", "pyelastica", dict(dt_factor=0.8, bending_inertia_scale=2.0)),
)
#: (ours, PyElastica) pairs compared in the ratio table, with what makes them comparable
PAIRS = (
    ("ours-auto", "PyE-rot1", "defaults of each (ours: auto damping, rot 2x, dt 0.8 L/c; PyE: 2w1, rot 1x, 0.6 L/c)"),
    ("ours-2w1", "PyE-rot1", "same damping 2w1; rotary inertia 2x (ours) vs physical (PyE)"),
    ("ours-2w1-rot1", "PyE-rot1", "same damping, both physical rotary inertia"),
    ("ours-2w1", "PyE-rot2", "same damping, both rot 2x, same dt 0.8 L/c: cost per step only"),
)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tol", type=float, default=1e-3)
    ap.add_argument("--repeat", type=int, default=3,
                    help="rounds; each round runs every variant (interleaved), least CPU time kept")
    ap.add_argument("--min-time", type=float, default=1.0,
                    help="short runs are repeated within the rounds for about this CPU time [s] per variant")
    args = ap.parse_args(argv)
    from solver import Material

    mat = Material.pet()
    warnings.simplefilter("ignore")
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} (1, 5, 15 min) at the start")
    fns = {"ours": run_ours, "pyelastica": run_pyelastica}
    res = {}
    for problem, n in (("cantilever", 20), ("tension", 20), ("tension", 100)):
        T1 = 2 * math.pi / omega1(problem, n, mat)
        t_ramp, t_max = 1.0 * T1, 40 * T1
        per_round = {}
        for label, code, kw in VARIANTS:
            first = fns[code](problem, n, args.tol, t_ramp, t_max, **kw)  # compile / warm up
            per_round[label] = max(1, int(args.min_time / args.repeat / max(first[4], 1e-6)))
            res[problem, n, label] = first
        for _ in range(max(1, args.repeat)):  # rounds: the variants interleaved under the same load
            for label, code, kw in VARIANTS:
                for _ in range(per_round[label]):
                    r = fns[code](problem, n, args.tol, t_ramp, t_max, **kw)
                    if r[4] < res[problem, n, label][4]:
                        res[problem, n, label] = r
    c = mat.wave_speed_m_s
    print(f"tolerance on the static answer: {args.tol:g}; wall = elapsed, cpu = process time (least over "
          f"{args.repeat} interleaved rounds, short runs repeated for ~{args.min_time:g} s); L/c = {LE / c:.3g} s")
    print(f"{'problem':>10} {'elem':>4} {'variant':>13} | {'wall s':>7} {'cpu s':>7} {'steps':>7} {'error':>9} "
          f"{'dt_s':>9} {'dt c/L':>6} | {'Mupd/cpu-s':>10} {'ns/el-step':>10}")
    for (problem, n, label), (w, st, err, dt, cpu) in res.items():
        print(f"{problem:>10} {n:>4} {label:>13} | {w:>7.3f} {cpu:>7.3f} {st:>7} {err:>9.2e} {dt:>9.2e} "
              f"{dt * c / LE:>6.2f} | {n * st / cpu / 1e6:>10.2f} {cpu / (n * st) * 1e9:>10.1f}")
    print()
    print(f"{'problem':>10} {'elem':>4} {'ours':>13} {'PyElastica':>10} | {'steps':>11} | {'cpu ratio':>9} "
          f"{'wall':>5} | comparable because")
    for problem, n in (("cantilever", 20), ("tension", 20), ("tension", 100)):
        for o, pe, why in PAIRS:
            ro, rp = res[problem, n, o], res[problem, n, pe]
            print(f"{problem:>10} {n:>4} {o:>13} {pe:>10} | {ro[1]:>5}/{rp[1]:<5} | {rp[4] / ro[4]:>9.1f} "
                  f"{rp[0] / ro[0]:>5.1f} | {why}")
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} (1, 5, 15 min) at the end")


if __name__ == "__main__":
    main()
