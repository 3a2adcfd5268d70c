"""Benchmark: energy-balance error against run time of long yarn-tension runs, over the step.

Dense contact creates energy step by step (the penalty's chatter, docs/solver.md "Contact
damping and the energy balance of long runs"); the slower the pull, the more steps and the more
energy. This runs the ``ring-spun`` yarn (15 μm elements, μ 0.3, restricted ends, mass scaling
1e9, the scenes' contact damping 0.3) to 30 % strain at one rate for each ``dt_safety`` and with
the energy guard off and on (``[solver] energy_guard``), and prints per run the energy-balance
error at 10, 20 and 30 % strain, the force at 30 %, the steps, the guard's reductions and the
CPU time. The 15 mm study run takes 26,553 steps at 100 mm/min; a 1 mm yarn takes as many at
6.67 mm/min.

The guard runs use the scenes' energy tolerance (5 %); the unguarded ones a tolerance of 50 %,
so that they run on past 5 % and show where they would have stopped.

Usage::

    nice python benchmarks/bench_yarn_energy.py                      # 1 mm, 20 mm/min, 0.8 0.65 0.56, guard off
    nice python benchmarks/bench_yarn_energy.py --rate 6.67 --dt-safety 0.8 --guard off on
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _yarn_scene import ring_spun_case, run_to_marks  # noqa: E402

MARKS = (0.1, 0.2, 0.3)


def run(mm: float, rate: float, dt_safety: float, guard: bool) -> dict:
    """One run to 30 % strain; returns the errors at ``MARKS`` and the costs."""
    case = ring_spun_case(mm, rate, contact={"friction": 0.3},
                          solver={"threads": "serial", "dt_safety": dt_safety, "energy_guard": guard,
                                  "energy_tolerance": 0.05 if guard else 0.5})
    sim = case.sim
    out = {"errors": [], "force_N": float("nan")}
    t0 = time.process_time()
    out["stopped"] = run_to_marks(case, MARKS, lambda k: out["errors"].append(sim.energies()["energy_balance_error"]))
    if not out["stopped"]:
        out["force_N"] = case.history_row()["force_N"]
    out.update(cpu_min=(time.process_time() - t0) / 60, steps=sim.n_steps, reductions=sim.dt_safety_reductions,
               final_dt_safety=sim.dt_safety)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mm", type=float, default=1.0, help="yarn length [mm] (default 1)")
    ap.add_argument("--rate", type=float, default=20.0, help="pull rate [mm/min] (default 20)")
    ap.add_argument("--dt-safety", type=float, nargs="+", default=[0.8, 0.65, 0.56])
    ap.add_argument("--guard", nargs="+", choices=["off", "on"], default=["off"])
    a = ap.parse_args(argv)
    print(f"ring-spun yarn {a.mm:g} mm, {a.rate:g} mm/min to 30 %, μ 0.3, contact damping 0.3, serial; "
          "errors = energy-balance error at 10 / 20 / 30 % strain")
    print(f"{'dt_safety':>9} {'guard':>5} {'err10%':>9} {'err20%':>9} {'err30%':>9} {'F30%_N':>8} {'steps':>7} "
          f"{'reduct':>6} {'final_s':>7} {'cpu_min':>7}  note")
    for g in a.guard:
        for s in a.dt_safety:
            r = run(a.mm, a.rate, s, g == "on")
            errs = [f"{e:9.3e}" for e in r["errors"]] + [f"{'-':>9}"] * (len(MARKS) - len(r["errors"]))
            print(f"{s:>9g} {g:>5} {' '.join(errs)} {r['force_N']:>8.4g} {r['steps']:>7d} {r['reductions']:>6d} "
                  f"{r['final_dt_safety']:>7.3g} {r['cpu_min']:>7.2f}  {r['stopped']}", flush=True)


if __name__ == "__main__":
    main()
