"""Solver throughput: element updates per second and cost per step vs number of elements.

Straight fibres of 100 elements each (r = 5 um, 15 um elements, PET), ends fixed, initial
transverse velocity (all element kernels busy, no contact). Serial and numba-parallel
kernels (``NUMBA_NUM_THREADS`` threads, default all cores) side by side, with the load average
(the machine is shared: the parallel speed-up needs idle cores). Includes the checks every 50
steps (stable step, energy balance). ns/el-step = serial wall time per element and step.

Run: ``nice python benchmarks/bench_solver.py [--max-elements 1000000] [--threads 2]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def build(n_elements, per_fibre=100):
    from solver import BeamSystem, Material

    nf = max(1, n_elements // per_fibre)
    z = np.arange(per_fibre + 1) * 15e-6
    nodes = np.zeros((nf, per_fibre + 1, 3))
    nodes[:, :, 0] = (np.arange(nf) % 1000)[:, None] * 20e-6
    nodes[:, :, 1] = (np.arange(nf) // 1000)[:, None] * 20e-6
    nodes[:, :, 2] = z[None, :]
    base = (np.arange(nf) * (per_fibre + 1))[:, None]
    e0 = (base + np.arange(per_fibre)[None, :]).ravel()
    el = np.c_[e0, e0 + 1]
    fib = np.repeat(np.arange(nf), per_fibre)
    return BeamSystem.from_arrays(nodes.reshape(-1, 3), el, 5e-6, Material.pet(), element_fibre=fib), nf, per_fibre


def bench(n_elements, parallel, target_s=1.0, repeat=3):
    """Seconds per step (least wall and least CPU time of ``repeat`` timed blocks of steps)."""
    from solver import FixedNodes, Simulation

    s, nf, pf = build(n_elements)
    ends = np.r_[np.arange(nf) * (pf + 1), np.arange(nf) * (pf + 1) + pf]
    sim = Simulation(s, bcs=[FixedNodes(ends)], parallel=parallel, check_every=50)
    sim.v[:, 0] = 0.01
    sim.step(2)  # warm-up (compilation is cached)
    n = 2
    while True:  # grow the block until it takes target_s
        t0 = time.perf_counter()
        sim.step(n)
        el = time.perf_counter() - t0
        if el > target_s or n >= 200_000:
            break
        n = int(n * max(2.0, 1.2 * target_s / max(el, 1e-6)))
    walls, cpus = [el], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        c0 = time.process_time()
        sim.step(n)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return s.n_elements, min(walls) / n, min(cpus) / n, n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-elements", type=int, default=1_000_000)
    ap.add_argument("--threads", type=int, default=None, help="numba threads for the parallel kernels")
    args = ap.parse_args(argv)
    import numba

    if args.threads:
        numba.set_num_threads(args.threads)
    sizes = [s for s in (1_000, 10_000, 100_000, 1_000_000) if s <= args.max_elements]
    from solver.integrate import PARALLEL_MIN_ELEMENTS

    print(f"numba threads: {numba.get_num_threads()}  (os.cpu_count() = {os.cpu_count()}); load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())} (1, 5, 15 min) at the start")
    print("wall = elapsed time, cpu = process time summed over threads (least of 3 blocks of steps; the machine is "
          f"shared); default: parallel from PARALLEL_MIN_ELEMENTS = {PARALLEL_MIN_ELEMENTS} elements")
    print(f"{'elements':>9} {'steps':>6} | {'serial s/step':>13} {'Mupd/s':>7} {'ns/el-step':>10} {'Mupd/cpu-s':>10} | "
          f"{'parallel s/step':>15} {'Mupd/s':>7} {'Mupd/cpu-s':>10} | speed-up (wall)")
    for n in sizes:
        E, ts, cs, ns = bench(n, False)
        _, tp, cp, _ = bench(n, True)
        print(f"{E:>9} {ns:>6} | {ts:>13.3e} {E / ts / 1e6:>7.2f} {ts / E * 1e9:>10.1f} {E / cs / 1e6:>10.2f} | "
              f"{tp:>15.3e} {E / tp / 1e6:>7.2f} {E / cp / 1e6:>10.2f} | {ts / tp:>6.2f}")
    print(f"load average at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")

if __name__ == "__main__":
    main()
