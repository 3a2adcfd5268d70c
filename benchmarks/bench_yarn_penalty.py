"""Benchmark: yarn force and penetration against run time over the contact penalty (``penalty_scale``).

The penalty stiffness sets the contact's stable step: with the group pairing (pinned here; the
tension scenes' default is now the node-chain contact) ``penalty_scale = 1`` gives a step about
0.6 of the beams' (the 15 mm study run: 1.02e-4 against 1.55e-4 s), so a softer penalty means fewer steps, and deeper penetration. This runs the
``ring-spun`` yarn (15 μm elements, μ 0.3, restricted ends, mass scaling 1e9, the scenes' contact
damping 0.3) to 30 % strain at one rate for each ``penalty_scale`` and prints per run the stable
step, the steps, the CPU time, the force at 10, 20 and 30 % strain and its difference from the
stiffest run, the penetration of the pairs in contact at 30 % (median and deepest, in fibre
radii) and the energy-balance error at 30 %.

Usage::

    nice python benchmarks/bench_yarn_penalty.py                          # 1 mm, 20 mm/min, 2 1 0.6 0.43
    nice python benchmarks/bench_yarn_penalty.py --rate 100 --penalty-scale 1 0.43 0.3
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _yarn_scene import ring_spun_case, run_to_marks  # noqa: E402

from solver import BeamContact  # noqa: E402

MARKS = (0.1, 0.2, 0.3)


def run(mm: float, rate: float, penalty_scale: float) -> dict:
    """One run to 30 % strain; returns the forces at ``MARKS``, the penetration at 30 % and the costs."""
    case = ring_spun_case(mm, rate, contact={"friction": 0.3, "penalty_scale": penalty_scale, "pairing": "groups"},
                          solver={"threads": "serial", "energy_tolerance": 0.5})
    sim = case.sim
    contact = next(p for p in sim.providers if isinstance(p, BeamContact))
    out = {"forces_N": [], "dt_s": sim.dt, "stiffness_N_m": contact.stiffness_N_m}
    t0 = time.process_time()
    out["stopped"] = run_to_marks(case, MARKS, lambda k: out["forces_N"].append(case.history_row()["force_N"]))
    r = float(np.median(contact._r))
    act = contact._p_fn > 0
    depth = -contact._p_gap[act] / r if act.any() else np.zeros(1)
    out.update(cpu_min=(time.process_time() - t0) / 60, steps=sim.n_steps,
               energy_err=sim.energies()["energy_balance_error"],
               pen_median=float(np.median(depth)), pen_max=float(depth.max()))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mm", type=float, default=1.0, help="yarn length [mm] (default 1)")
    ap.add_argument("--rate", type=float, default=20.0, help="pull rate [mm/min] (default 20)")
    ap.add_argument("--penalty-scale", type=float, nargs="+", default=[2.0, 1.0, 0.6, 0.43])
    args = ap.parse_args(argv)
    rows = [(ps, run(args.mm, args.rate, ps)) for ps in args.penalty_scale]
    ref = max(rows, key=lambda r: r[0])[1]["forces_N"]
    print(f"ring-spun yarn, {args.mm:g} mm, {args.rate:g} mm/min to 30 %; force difference against "
          f"penalty_scale {max(args.penalty_scale):g}")
    print("| penalty_scale | k [N/m] | dt [s] | steps | CPU [min] | force at 10 / 20 / 30 % [N] "
          "| vs stiffest [%] | penetration median / max [r] | energy error |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for ps, o in rows:
        f = o["forces_N"]
        diff = " / ".join(f"{100 * (a / b - 1):+.1f}" for a, b in zip(f, ref))
        print(f"| {ps:g} | {o['stiffness_N_m']:.3g} | {o['dt_s']:.3g} | {o['steps']} | {o['cpu_min']:.2f} "
              f"| {' / '.join(f'{a:.2f}' for a in f)} | {diff} | {o['pen_median']:.3f} / {o['pen_max']:.2f} "
              f"| {o['energy_err']:.1e} |" + (f" {o['stopped']}" if o["stopped"] else ""))


if __name__ == "__main__":
    main()
