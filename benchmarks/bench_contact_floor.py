"""Benchmark: the least a segment-pair narrow phase can cost in a dense yarn, against the contact-free step.

Runs the ``ring-spun`` yarn (15 μm elements, μ 0.3, 100 mm/min, mass scaling 1e9, serial
kernels) to a strain (default 15 %), then times in one process, interleaved (CPU time, best of
five):

- the whole step of the same yarn without ``[contact]`` (beams, integration, reference points);
- loading the node coordinates of every candidate pair that is not provably apart (the pairs
  whose closest points pass 1 of the pair kernel computes);
- the segment–segment closest points of those pairs and their centreline distances, with
  nothing else (no forces, friction or group minima);
- the whole contact step (serial contact kernels too, rebuilds included).

and prints the counts per element (candidates, not provably apart, in contact) and the ratios to
the contact-free step. Whatever the rest of the contact costs, the closest points are its floor.

Usage::

    nice python benchmarks/bench_contact_floor.py                 # 3 mm, 15 %
    nice python benchmarks/bench_contact_floor.py --mm 1 --strain 0.2
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ct2fibre._shared._segment_kernels import segment_closest_params  # noqa: E402
from solver._kernels.contact import _LB_TOL, _SM_CUT  # noqa: E402
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _yarn_scene import ring_spun_case  # noqa: E402


@njit(cache=True)
def _closest_only(x, el, pairs, idx, out):
    for q in range(idx.shape[0]):
        k = idx[q]
        i = pairs[k, 0]
        j = pairs[k, 1]
        a0, a1, b0, b1 = el[i, 0], el[i, 1], el[j, 0], el[j, 1]
        s, t = segment_closest_params(x[a0, 0], x[a0, 1], x[a0, 2], x[a1, 0], x[a1, 1], x[a1, 2],
                                      x[b0, 0], x[b0, 1], x[b0, 2], x[b1, 0], x[b1, 1], x[b1, 2])
        cx = (x[a0, 0] + s * (x[a1, 0] - x[a0, 0])) - (x[b0, 0] + t * (x[b1, 0] - x[b0, 0]))
        cy = (x[a0, 1] + s * (x[a1, 1] - x[a0, 1])) - (x[b0, 1] + t * (x[b1, 1] - x[b0, 1]))
        cz = (x[a0, 2] + s * (x[a1, 2] - x[a0, 2])) - (x[b0, 2] + t * (x[b1, 2] - x[b0, 2]))
        out[q] = np.sqrt(cx * cx + cy * cy + cz * cz)


@njit(cache=True)
def _loads_only(x, el, pairs, idx, out):
    for q in range(idx.shape[0]):
        k = idx[q]
        i = pairs[k, 0]
        j = pairs[k, 1]
        a0, a1, b0, b1 = el[i, 0], el[i, 1], el[j, 0], el[j, 1]
        out[q] = (x[a0, 0] + x[a1, 1] + x[a0, 2] + x[a1, 0]) * (x[b0, 0] + x[b1, 1] + x[b1, 2] + x[b0, 1])


def _case(mm: float, contact: bool):
    return ring_spun_case(mm, contact={"friction": 0.3, "threads": "serial"} if contact else None,
                          solver={"threads": "serial"})


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mm", type=float, default=3.0, help="yarn length [mm] (default 3)")
    ap.add_argument("--strain", type=float, default=0.15, help="strain to run to first (default 0.15)")
    a = ap.parse_args(argv)
    case = _case(a.mm, True)
    sim = case.sim
    c = sim.providers[0]
    t0 = time.perf_counter()
    while case.strain_of_t(sim.t) < a.strain:
        sim.step(100)
    print(f"ring-spun yarn {a.mm:g} mm at {100 * case.strain_of_t(sim.t):.1f} % strain after {sim.n_steps} steps "
          f"({time.perf_counter() - t0:.0f} s)")
    free = _case(a.mm, False).sim
    free.step(20)
    x = np.ascontiguousarray(sim.x)
    pairs, el = c._pairs, c._el
    rr = c._r[pairs[:, 0]] + c._r[pairs[:, 1]]
    lb = c._sigma * (c._g_ref + rr) - rr - c._disp_el[pairs[:, 0]] - c._disp_el[pairs[:, 1]]
    cut = _SM_CUT * c._smooth if c._groups and c._smooth > 0 else 0.0
    idx = np.nonzero(~(lb > _LB_TOL * rr + cut))[0].astype(np.int64)  # (pass 1's test, without the ramp-out case)
    out = np.zeros(len(idx))
    _closest_only(x, el, pairs, idx, out)
    _loads_only(x, el, pairs, idx, out)
    res = {"free": [], "loads": [], "closest": [], "contact": []}
    for _ in range(5):
        t = time.process_time()
        free.step(100)
        res["free"].append((time.process_time() - t) / 100)
        t = time.process_time()
        _loads_only(x, el, pairs, idx, out)
        res["loads"].append(time.process_time() - t)
        t = time.process_time()
        _closest_only(x, el, pairs, idx, out)
        res["closest"].append(time.process_time() - t)
        t = time.process_time()
        sim.step(20)
        res["contact"].append((time.process_time() - t) / 20)
    b = {k: min(v) for k, v in res.items()}
    E = sim.system.n_elements
    n_act = int(np.sum(c._p_fn > 0))
    print(f"{E} elements; candidate pairs {c.n_pairs} ({c.n_pairs / E:.2f} per element), not provably apart "
          f"{len(idx)} ({len(idx) / E:.2f}), in contact {n_act} ({n_act / E:.2f})")
    print(f"{'measured (CPU time, best of 5)':<44} {'ms':>8} {'ns/pair':>8} {'x free step':>11}")
    print(f"{'contact-free step':<44} {1e3 * b['free']:>8.2f} {'':>8} {1.0:>11.2f}")
    for key, label in (("loads", "load the pairs' node coordinates"), ("closest", "closest points of those pairs")):
        print(f"{label:<44} {1e3 * b[key]:>8.2f} {1e9 * b[key] / len(idx):>8.1f} {b[key] / b['free']:>11.2f}")
    print(f"{'whole contact step':<44} {1e3 * b['contact']:>8.2f} {'':>8} "
          f"{b['contact'] / b['free']:>11.2f}")
    print(f"closest points of the pairs in contact only: {b['closest'] * n_act / len(idx) / b['free']:.2f} x the "
          "contact-free step")


if __name__ == "__main__":
    main()
