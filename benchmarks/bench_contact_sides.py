"""Benchmark: the node-chain contact seen from one side or both, against the contact-free step.

Runs the ``ring-spun`` yarn (15 μm elements, μ 0.3, 100 mm/min, mass scaling 1e9, serial
kernels) to a strain (default 15 %) with ``[contact] sides = "one"`` and ``"both"``, builds the
same yarn without ``[contact]``, then times the three in one process, interleaved (CPU time, best
of ``--rounds`` rounds of 20 steps). Prints, per run, the entries (in contact), the yarn force at
the strain and its difference from both sides' (the error of one side), the whole step and the
part of it in the entries' forces and scatter (``force_time_s``) and in the skin test and rebuilds
(``search_time_s``, both wall time of the serial kernels), each also as a multiple of the
contact-free step (issue #7: contact should add less than 2x).

Usage::

    nice python benchmarks/bench_contact_sides.py                 # 3 mm, 15 %
    nice python benchmarks/bench_contact_sides.py --mm 1 --strain 0.25
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _yarn_scene import ring_spun_case  # noqa: E402


def _case(mm: float, sides: str | None):
    contact = None if sides is None else {"friction": 0.3, "threads": "serial", "pairing": "node-chain",
                                          "sides": sides}
    return ring_spun_case(mm, contact=contact, solver={"threads": "serial"})


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mm", type=float, default=3.0, help="yarn length [mm] (default 3)")
    ap.add_argument("--strain", type=float, default=0.15, help="strain to run to first (default 0.15)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved timing rounds of 20 steps (default 5)")
    a = ap.parse_args(argv)
    runs, force = {}, {}
    for sides in ("one", "both"):
        case = _case(a.mm, sides)
        sim = case.sim
        t0 = time.process_time()
        while case.strain_of_t(sim.t) < a.strain:
            sim.step(100)
        force[sides] = case.history_row()["force_N"]
        print(f"{sides} side(s): {a.mm:g} mm yarn at {100 * case.strain_of_t(sim.t):.2f} % strain after {sim.n_steps} "
              f"steps, {time.process_time() - t0:.0f} s CPU", flush=True)
        runs[sides] = sim
    free = _case(a.mm, None).sim
    free.step(20)
    runs["contact-free"] = free
    best = {k: float("inf") for k in runs}
    parts = {k: [float("inf"), float("inf")] for k in runs}
    for _ in range(a.rounds):
        for k, sim in runs.items():
            c = sim.providers[0] if sim.providers else None
            f0, s0 = (c.force_time_s, c.search_time_s) if c else (0.0, 0.0)
            t0 = time.process_time()
            sim.step(20)
            best[k] = min(best[k], (time.process_time() - t0) / 20)
            if c:
                parts[k][0] = min(parts[k][0], (c.force_time_s - f0) / 20)
                parts[k][1] = min(parts[k][1], (c.search_time_s - s0) / 20)
    ref = best["contact-free"]
    print(f"\n| run | entries (in contact) | force at {100 * a.strain:g} % [N] | vs both sides | step [ms] (x contact-free) "
          "| entries' forces [ms] (x) | skin test and rebuilds [ms] (x) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for k, sim in runs.items():
        ms = f"{1e3 * best[k]:.2f} ({best[k] / ref:.2f}x)"
        if not sim.providers:
            print(f"| {k} | - | - | - | {ms} | - | - |")
            continue
        c = sim.providers[0]
        dev = (force[k] - force["both"]) / force["both"]
        print(f"| {k} side{'s' if k == 'both' else ''} | {c.n_entries:,} ({c.n_active:,}) | {force[k]:.3f} | "
              f"{100 * dev:+.2f} % | {ms} | {1e3 * parts[k][0]:.2f} ({parts[k][0] / ref:.2f}x) | "
              f"{1e3 * parts[k][1]:.2f} ({parts[k][1] / ref:.2f}x) |")
    print("\n(the contact adds (step - contact-free) / contact-free; the forces are read at the end of the "
          "100-step chunk that passed the strain)")


if __name__ == "__main__":
    main()
