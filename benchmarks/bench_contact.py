"""Contact benchmark: twisted fibre bundles, 10 -> 300 fibres.

Prints tables:
  A. the contact provider alone under a prescribed motion (twist + jitter, rebuilds included):
     candidate pairs, active pairs, time per step, share in the broad phase, scaling per element;
  B. full explicit steps with and without contact (needs the solver core): cost ratio;
  C. the same small bundle (10 rods x 100 elements) in PyElastica's RodRodContact (all element
     pairs, no friction) against this solver, wall time per step.

Run:  /work/venv/bin/python benchmarks/bench_contact.py [--quick] [--tables ABC]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solver.contact import BeamContact  # noqa: E402
from solver.verify.contact_cases import _hex_points, twisted_bundle  # noqa: E402

R = 5e-6


def table_a(sizes, n_el, n_steps):
    print("\nA. contact provider alone (prescribed twist + jitter), %d elements per fibre" % n_el)
    print(f"{'fibres':>7} {'elements':>9} {'pairs':>8} {'active':>7} {'rebuilds':>8} "
          f"{'us/step':>9} {'search %':>9} {'ns/elem/step':>13}")
    rows = []
    for nf in sizes:
        x0, el, fib = twisted_bundle(nf, n_el, radius_m=R, compaction=0.98)
        sysm = SimpleNamespace(x0=x0, elements=el, radius_m=R, element_fibre=fib,
                               material=SimpleNamespace(E1_Pa=7.02e9))
        m = np.full(len(x0), 1e-10)
        c = BeamContact(friction=0.3, overclosure="keep")
        c.prepare(sysm, m)
        rng = np.random.default_rng(0)
        z = x0[:, 2] / x0[:, 2].max()
        dt = 1e-8
        f = np.zeros_like(x0)
        mom = np.zeros_like(x0)
        jitter = rng.normal(scale=0.02 * R, size=x0.shape)
        # warm-up (compile) then time
        c.add_forces(0.0, dt, x0, np.zeros_like(x0), f, mom)
        c.search_time_s = c.force_time_s = 0.0
        t0 = time.perf_counter()
        x_prev = x0
        for k in range(1, n_steps + 1):
            ang = 0.05 * z * k / n_steps  # slow extra twist
            ca, sa = np.cos(ang), np.sin(ang)
            x = np.c_[ca * x0[:, 0] - sa * x0[:, 1], sa * x0[:, 0] + ca * x0[:, 1], x0[:, 2]]
            x += jitter * np.sin(0.3 * k)
            v = (x - x_prev) / dt
            f[:] = 0.0
            c.add_forces(k * dt, dt, x, v, f, mom)
            x_prev = x
        wall = time.perf_counter() - t0
        per = wall / n_steps
        rows.append((nf, el.shape[0], c.n_pairs, c.n_active, c.n_rebuilds - 1, per))
        print(f"{nf:7d} {el.shape[0]:9d} {c.n_pairs:8d} {c.n_active:7d} {c.n_rebuilds - 1:8d} "
              f"{per * 1e6:9.1f} {100 * c.search_time_s / wall:9.1f} {per / el.shape[0] * 1e9:13.1f}")
    if len(rows) > 1:
        e = np.log([r[1] for r in rows])
        t = np.log([r[5] for r in rows])
        print(f"scaling exponent (time ~ elements^p): p = {np.polyfit(e, t, 1)[0]:.2f}")
    return rows


def _bundle_system(nf, n_el, compaction):
    from solver import BeamSystem, Material

    x0, el, fib = twisted_bundle(nf, n_el, radius_m=R, compaction=compaction)
    return BeamSystem.from_arrays(x0, el, R, Material.pet(), element_fibre=fib), n_el + 1


def _bundle_bcs(nf, nn, strain=0.01, duration_s=1e-4):
    from solver import ReferencePoint, SmoothRamp

    bottom = np.arange(nf) * nn
    top = bottom + nn - 1
    return [ReferencePoint(bottom, fixed=True),
            ReferencePoint(top, displacement=SmoothRamp((0, 0, strain * 3 * R * (nn - 1)), duration_s))]


def table_b(sizes, n_el, n_steps, pairing="nodes", chunks=10):
    """Full explicit steps of a twisted bundle in tension, with and without contact.

    Time per step = the best of ``chunks`` chunks of ``n_steps / chunks`` steps (the shared
    machine preempts; the best chunk is the code's own cost).
    """
    from solver import Simulation
    from solver.contact import BeamContact

    print(f"\nB. full explicit steps, twisted bundle in tension (touching fibres, mu = 0.3, pairing {pairing!r}), "
          f"{n_el} elements per fibre, mass scaling 1e4; best of {chunks} chunks of {n_steps // chunks} steps")
    print(f"{'fibres':>7} {'elements':>9} {'no contact us/step':>19} {'contact us/step':>16} {'ratio':>6} "
          f"{'search %':>9} {'pairs+forces %':>15} {'active':>7} {'rebuilds':>8}")
    rows = []
    for nf in sizes:
        s, nn = _bundle_system(nf, n_el, 1.0)
        res = {}
        for with_contact in (False, True):
            c = (BeamContact(friction=0.3, overclosure="ramp", overclosure_ramp_s=2e-5, pairing=pairing)
                 if with_contact else None)
            sim = Simulation(s, _bundle_bcs(nf, nn), [c] if c else [], mass_scaling=1e4, damping_per_s=1e5,
                             energy_tolerance=10.0,  # timing only (accuracy: solver/verify/contact_cases.py)
                             check_every=50)
            sim.step(50)  # compile / warm up
            if c:
                c.search_time_s = c.force_time_s = 0.0
                r0 = c.n_rebuilds
            per = max(1, n_steps // chunks)
            best = np.inf
            t_all = time.perf_counter()
            for _ in range(chunks):
                t0 = time.perf_counter()
                sim.step(per)
                best = min(best, (time.perf_counter() - t0) / per)
            res[with_contact] = (best, c, (c.n_rebuilds - r0) if c else 0, sim, time.perf_counter() - t_all)
        w0 = res[False][0]
        w1, c, nreb, sim, tot = res[True]  # shares: of the whole contact run's wall time
        rows.append((nf, s.n_elements, w0, w1))
        print(f"{nf:7d} {s.n_elements:9d} {w0 * 1e6:19.1f} {w1 * 1e6:16.1f} {w1 / w0:6.2f} "
              f"{100 * c.search_time_s / tot:9.1f} {100 * c.force_time_s / tot:15.1f} {c.n_active:7d} {nreb:8d}")
    if len(rows) > 1:
        e = np.log([r[1] for r in rows])
        for k, lab in ((2, "no contact"), (3, "contact")):
            p = np.polyfit(e, np.log([r[k] for r in rows]), 1)[0]
            print(f"scaling exponent (time/step ~ elements^p), {lab}: p = {p:.2f}")
    return rows


def _elastica_scene(n_rods, n_el, dt, n_steps, compaction=0.98):
    """10 touching rods in PyElastica: all rod pairs in RodRodContact (no friction), one end fixed, end force."""
    import elastica as ea

    class Scene(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Contact, ea.Damping):
        pass

    sc = Scene()
    xy = _hex_points(n_rods, 2 * R * compaction)
    L = 3 * R * n_el
    rods = []
    for p in xy:
        rod = ea.CosseratRod.straight_rod(n_el, np.array([p[0], p[1], 0.0]), np.array([0.0, 0.0, 1.0]),
                                          np.array([1.0, 0.0, 0.0]), L, R, 1380.0, youngs_modulus=7.02e9,
                                          shear_modulus=7.02e9 / (2 * 1.34))
        sc.append(rod)
        rods.append(rod)
    ea_ = 7.02e9 * np.pi * R * R
    for rod in rods:
        sc.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
        sc.add_forcing_to(rod).using(ea.EndpointForces, np.zeros(3), np.array([0, 0, 0.01 * ea_]),
                                     ramp_up_time=n_steps * dt)
        sc.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=1e-3, time_step=dt)
    for i in range(n_rods):
        for j in range(i + 1, n_rods):
            sc.detect_contact_between(rods[i], rods[j]).using(ea.RodRodContact, k=1e3, nu=0.0)
    sc.finalize()
    return sc, rods


def table_c(n_rods=10, n_el=100, n_steps=60):
    """Wall time: PyElastica RodRodContact vs this solver on the same small touching bundle."""
    from solver import Simulation
    from solver.contact import BeamContact

    print(f"\nC. {n_rods} touching rods x {n_el} elements (straight, compaction 0.98), one end fixed, end pulled")
    print(f"{'code':>34} {'dt [s]':>10} {'steps':>6} {'steps/s':>9} {'wall/us sim [s]':>16} {'finite':>7}")
    try:
        import elastica as ea
    except ImportError:
        print("  PyElastica not installed (/work/venv/bin/pip install pyelastica): skipped")
        ea = None
    if ea is not None:
        dl = 3 * R
        for dt in (0.1 * dl * np.sqrt(1380 / 7.02e9), 0.5 * dl * np.sqrt(1380 / 7.02e9)):
            sc, rods = _elastica_scene(n_rods, n_el, dt, n_steps)
            stepper = ea.PositionVerlet()
            t = np.float64(0.0)
            t = stepper.step(sc, t, np.float64(dt))  # compile
            t0 = time.perf_counter()
            for _ in range(n_steps):
                t = stepper.step(sc, t, np.float64(dt))
            wall = time.perf_counter() - t0
            ok = all(np.isfinite(r.position_collection).all() for r in rods)
            print(f"{'PyElastica RodRodContact (45 pairs)':>34} {dt:10.3g} {n_steps:6d} {n_steps / wall:9.1f} "
                  f"{wall / (n_steps * dt) * 1e-6:16.3g} {str(ok):>7}")
    x0, el, fib = twisted_bundle(n_rods, n_el, radius_m=R, compaction=0.98, surface_angle_deg=0.0)
    from solver import BeamSystem, Material

    s = BeamSystem.from_arrays(x0, el, R, Material.pet(), element_fibre=fib)
    for label, ms in (("this solver, mu 0.3, no mass scaling", 1.0), ("this solver, mu 0.3, mass scaling 1e4", 1e4)):
        c = BeamContact(friction=0.3)
        sim = Simulation(s, _bundle_bcs(n_rods, n_el + 1), [c], mass_scaling=ms, damping_per_s=1e5)
        sim.step(20)
        k = 20 * n_steps
        t0 = time.perf_counter()
        sim.step(k)
        wall = time.perf_counter() - t0
        ok = bool(np.isfinite(sim.x).all())
        print(f"{label:>34} {sim.dt:10.3g} {k:6d} {k / wall:9.1f} {wall / (k * sim.dt) * 1e-6:16.3g} {str(ok):>7}")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--tables", default="ABC")
    ap.add_argument("--pairing", default="nodes", choices=("nodes", "groups"), help="table B contact pairing")
    args = ap.parse_args(argv)
    sizes = [10, 30, 100] if args.quick else [10, 30, 100, 300]
    if "A" in args.tables:
        table_a(sizes, 50, 200 if args.quick else 500)
    if "B" in args.tables:
        table_b(sizes, 50, 100 if args.quick else 300, pairing=args.pairing)
    if "C" in args.tables:
        table_c(n_steps=20 if args.quick else 60)


if __name__ == "__main__":
    main()
