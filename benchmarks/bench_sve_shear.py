"""Benchmark: sve-shear (seed 002) on small SVEs — does the model reproduce the seed's trends?

Seed 002's qualitative findings (REFERENCE.md; seed text section 3): τ is low in the first third
of the shear angle range, rises slightly in the second and strongly in the last (with the fibre
volume content); higher friction gives higher τ; a higher shear velocity gives clearly higher τ
(inertia). This script runs small SVEs (default a = 15 mean radii, κ = 2, 30°, replicates
averaged by the sve-shear sweep on a dask LocalCluster) for the standard set and for μ and v
variations, and prints the mean τ by third of the range, with wall times.

Measured 2026-12-15 (``--side 30 --replicates 2 --cases standard,mu0.38,v10 --mass-scaling 1e8
--workers 1``, 81 s, after the run-away check began to count the shear frame's work as supplied
energy): mean τ by third of the range (kPa)

    standard (μ 0.24, v 1 %/ms)   888 / 12,500 / 39,900   2/2 runs, max energy error 0.77 %
    μ 0.38                        470 /  8,340 / 31,200   1/2 runs (one stops at 5.3 %, beam-beam
                                                          contact bookkeeping under friction)
    v 10 %/ms                  16,000 / 18,000 / 44,400   2/2 runs, max energy error 0.11 %

so the rise with shear angle and the higher stress at the higher velocity show; the friction
trend does not on these small SVEs (the seed finds small SVEs too small for trends). Before that
fix one v 10 replicate stopped on the run-away check. KE/U reaches 6-21: these SVEs are dynamic.

Usage::

    nice python benchmarks/bench_sve_shear.py [--side 15] [--replicates 3] [--workers 2] [--mass-scaling 1e7]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def run(side: float, replicates: int, workers: int, *, mu: float, v: float, sigma0: float, out: Path,
        mass_scaling: float, energy_tolerance: float) -> dict:
    from solver.scenes import run_scene
    from solver.scenes.sve_shear import average_curves

    scene = {
        "name": f"sve-mu{mu}-v{v}-s{sigma0}",
        "geometry": {"element_length_um": 15,
                     "sve": {"side_length_radii": side, "kappa": 2, "replicates": replicates, "seed": 0}},
        "material": {"name": "carbon"}, "contact": {"friction": mu},
        "load": {"kind": "sve-shear", "shear_angle_deg": 30, "velocity_pct_diag_per_ms": v,
                 "initial_stress_MPa": sigma0, "mass_scaling": mass_scaling},
        "output": {"history": ["force", "contact", "energy"], "frames": 0, "records": 60, "renders": False},
        "solver": {"energy_tolerance": energy_tolerance, "threads": "serial"},
    }
    t = time.perf_counter()
    res = run_scene(scene, out, n_workers=workers)
    wall = time.perf_counter() - t
    ok = [r for r in res.runs if len(r.history.get("shear_angle_rad", [])) > 1]
    x, mean, _, _ = average_curves([(r.history["shear_angle_rad"], r.history["shear_stress_Pa"]) for r in ok])
    thirds = [float(np.mean(mean[i])) / 1e3 for i in np.array_split(np.arange(len(x)), 3)]
    steps = sum(int(r.summary.get("n_steps", 0)) for r in res.runs)
    err = max(float(np.nanmax(r.history["energy_balance_error"])) for r in ok)
    # kinetic / internal energy once the shear is under way (past the first tenth of the records)
    ke = max(float(np.nanmax(np.asarray(r.history["kinetic_J"])[len(r.history["kinetic_J"]) // 10:]
                             / np.maximum(np.asarray(r.history["internal_J"])[len(r.history["kinetic_J"]) // 10:],
                                          1e-300))) for r in ok)
    return {"status": res.status, "thirds_kPa": thirds, "wall_s": wall, "steps": steps, "energy_err": err, "ke_u": ke,
            "complete": sum(r.status == "complete" for r in res.runs), "n": len(res.runs)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--side", type=float, default=15.0, help="SVE side in mean radii (seed: 15, 30, 50)")
    ap.add_argument("--replicates", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--mass-scaling", type=float, default=1e7)
    ap.add_argument("--energy-tolerance", type=float, default=0.05,
                    help="energy-balance tolerance (default 0.05, the solver's; measured < 1 %% on the "
                         "standard 50-radii SVE to 30°)")
    ap.add_argument("--cases", default="standard,mu0.16,mu0.38,v10,s0")
    args = ap.parse_args(argv)
    all_cases = {"standard": ("standard (μ 0.24, v 1, σ0 40)", 0.24, 1.0, 40.0), "mu0.16": ("μ 0.16", 0.16, 1.0, 40.0),
                 "mu0.38": ("μ 0.38", 0.38, 1.0, 40.0), "v10": ("v 10 %/ms", 0.24, 10.0, 40.0),
                 "s0": ("σ0 0", 0.24, 1.0, 0.0)}
    cases = [all_cases[c] for c in args.cases.split(",")]
    print(f"sve-shear, a = {args.side:g} mean radii, κ = 2, to 30°, carbon, mass scaling {args.mass_scaling:g}, "
          f"energy tolerance {args.energy_tolerance:g}, {args.replicates} replicates averaged "
          "(τ in kPa by third of the shear angle range)")
    print(f"{'case':<30} {'τ 1st':>9} {'τ 2nd':>9} {'τ 3rd':>9} {'runs ok':>7} {'steps':>7} {'wall_s':>7} "
          f"{'max E err':>9} {'max KE/U':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for k, (name, mu, v, s0) in enumerate(cases):
            r = run(args.side, args.replicates, args.workers, mu=mu, v=v, sigma0=s0, out=Path(tmp) / f"c{k}",
                    mass_scaling=args.mass_scaling, energy_tolerance=args.energy_tolerance)
            t1, t2, t3 = r["thirds_kPa"]
            print(f"{name:<30} {t1:>9.3g} {t2:>9.3g} {t3:>9.3g} {r['complete']:>3}/{r['n']:<3} {r['steps']:>7} "
                  f"{r['wall_s']:>7.1f} {r['energy_err']:>9.2e} {r['ke_u']:>8.3g}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
