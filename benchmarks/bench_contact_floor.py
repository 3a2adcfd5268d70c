"""Benchmark: the least a segment-pair narrow phase can cost in a dense yarn, against the contact-free step.

Runs the ``ring-spun`` yarn (15 μm elements, μ 0.3, 100 mm/min, mass scaling 1e9, serial
kernels) to a strain (default 15 %), then times in one process, interleaved (CPU time, best of
five):

- the whole step of the same yarn without ``[contact]`` (beams, integration, reference points);
- loading the node coordinates of every candidate pair that is not provably apart (the pairs
  whose closest points pass 1 of the pair kernel computes);
- the segment–segment closest points of those pairs and their centreline distances, with
  nothing else (no forces, friction or group minima);
- the whole contact step (serial contact kernels too, rebuilds included);
- the solver's node-chain contact (``pairing = "node-chain"``, :class:`solver.NodeChainContact`)
  on the same yarn run to the same strain at its own step: its whole step, and the part of it
  in the entries' forces and scatter (``force_time_s``) and in the skin test and rebuilds
  (``search_time_s``), wall time of the serial kernels;
- an estimate for another contact model: a node-to-segment pass over the (node, partner fibre)
  contacts of the pairs in contact (each node of both fibres against the partner's segments, the
  partner element tracked by walking along its chain; gap, normal, penalty and damping, the
  solver's Coulomb stick spring, scatter to three nodes). It is a prototype for timing only: no candidate list or
  its upkeep, no energy bookkeeping, no treatment of kinks, and it does not enter the solver.

and prints the counts per element (candidates, not provably apart, in contact) and the ratios to
the contact-free step. Whatever the rest of the contact costs, the closest points are the floor of
a segment-pair narrow phase; the node-to-segment row shows what one evaluation per node and
partner fibre would cost instead.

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
from solver._kernels.contact import _LB_TOL, _SM_CUT, _coulomb, _tangent_spring  # noqa: E402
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


@njit(cache=True)
def _node_to_segment(x, v, el, nxt, prv, r, node_r, m, cn, ce, ut, kn, kt, zeta, mu, dt, f):
    """Node-to-segment penalty, damping and Coulomb friction for contacts (node cn[k], partner
    element ce[k], tracked in place), forces added to f; returns the elastic energy (timing prototype)."""
    e_el = 0.0
    for k in range(cn.shape[0]):
        p = cn[k]
        e = ce[k]
        t = 0.0
        for _ in range(3):  # walk along the partner chain to the segment that p projects into
            a0 = el[e, 0]
            a1 = el[e, 1]
            dx = x[a1, 0] - x[a0, 0]
            dy = x[a1, 1] - x[a0, 1]
            dz = x[a1, 2] - x[a0, 2]
            t = ((x[p, 0] - x[a0, 0]) * dx + (x[p, 1] - x[a0, 1]) * dy + (x[p, 2] - x[a0, 2]) * dz) / (
                dx * dx + dy * dy + dz * dz)
            if t < 0.0 and prv[e] >= 0:
                e = prv[e]
            elif t > 1.0 and nxt[e] >= 0:
                e = nxt[e]
            else:
                break
        ce[k] = e
        t = min(max(t, 0.0), 1.0)
        a0 = el[e, 0]
        a1 = el[e, 1]
        cx = x[p, 0] - (x[a0, 0] + t * (x[a1, 0] - x[a0, 0]))
        cy = x[p, 1] - (x[a0, 1] + t * (x[a1, 1] - x[a0, 1]))
        cz = x[p, 2] - (x[a0, 2] + t * (x[a1, 2] - x[a0, 2]))
        d = np.sqrt(cx * cx + cy * cy + cz * cz)
        g = d - node_r[p] - r[e]
        if g >= 0.0:
            ut[k, 0] = 0.0
            ut[k, 1] = 0.0
            ut[k, 2] = 0.0
            continue
        nx = cx / d
        ny = cy / d
        nz = cz / d
        vx = v[p, 0] - (v[a0, 0] + t * (v[a1, 0] - v[a0, 0]))
        vy = v[p, 1] - (v[a0, 1] + t * (v[a1, 1] - v[a0, 1]))
        vz = v[p, 2] - (v[a0, 2] + t * (v[a1, 2] - v[a0, 2]))
        vn = vx * nx + vy * ny + vz * nz
        mj = (1.0 - t) * m[a0] + t * m[a1]
        meff = m[p] * mj / (m[p] + mj)
        fn = -0.5 * kn * g - 2.0 * zeta * np.sqrt(0.5 * kn * meff) * vn  # (half from each side)
        if fn < 0.0:
            fn = 0.0
        e_el += 0.25 * kn * g * g
        vtx = vx - vn * nx
        vty = vy - vn * ny
        vtz = vz - vn * nz
        ux, uy, uz, _ = _tangent_spring(ut[k, 0], ut[k, 1], ut[k, 2], nx, ny, nz)  # (the solver's friction)
        ftx, fty, ftz, ux, uy, uz, _ = _coulomb(ux + vtx * dt, uy + vty * dt, uz + vtz * dt, vtx, vty, vtz,
                                                0.5 * kt, 2.0 * zeta * np.sqrt(0.5 * kt * meff), mu * fn)
        ut[k, 0] = ux
        ut[k, 1] = uy
        ut[k, 2] = uz
        fx = fn * nx + ftx
        fy = fn * ny + fty
        fz = fn * nz + ftz
        f[p, 0] += fx
        f[p, 1] += fy
        f[p, 2] += fz
        f[a0, 0] -= (1.0 - t) * fx
        f[a0, 1] -= (1.0 - t) * fy
        f[a0, 2] -= (1.0 - t) * fz
        f[a1, 0] -= t * fx
        f[a1, 1] -= t * fy
        f[a1, 2] -= t * fz
    return e_el


def _node_contacts(c, n_nodes: int):
    """(node, partner element) of each (node, partner fibre) contact of the pairs in contact, the
    chains' previous / next elements and the nodes' radii, for :func:`_node_to_segment`."""
    el, chain, r = c._el, c._chain, c._r
    E = el.shape[0]
    nxt = np.full(E, -1, np.int64)
    prv = np.full(E, -1, np.int64)
    by_start = np.full(n_nodes, -1, np.int64)
    by_start[el[:, 0]] = np.arange(E)  # (chains: the element starting at a node, one per node)
    f = by_start[el[:, 1]]
    ok = (f >= 0) & (chain[np.maximum(f, 0)] == chain)
    nxt[ok] = f[ok]
    prv[f[ok]] = np.flatnonzero(ok)
    a = c._pairs[c._p_fn > 0]
    nodes = np.r_[el[a[:, 0], 0], el[a[:, 0], 1], el[a[:, 1], 0], el[a[:, 1], 1]]
    start = np.r_[a[:, 1], a[:, 1], a[:, 0], a[:, 0]]
    _, first = np.unique(nodes.astype(np.int64) * (int(chain.max()) + 1) + chain[start], return_index=True)
    node_r = np.zeros(n_nodes)
    node_r[el[:, 0]] = r
    node_r[el[:, 1]] = r
    return np.ascontiguousarray(nodes[first]), np.ascontiguousarray(start[first]), nxt, prv, node_r


def _case(mm: float, contact: bool, pairing: str = "groups"):
    return ring_spun_case(mm, contact={"friction": 0.3, "threads": "serial", "pairing": pairing} if contact else None,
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
    nc_case = _case(a.mm, True, "node-chain")
    nc = nc_case.sim
    while nc_case.strain_of_t(nc.t) < a.strain:
        nc.step(100)
    cnc = nc.providers[0]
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
    cn, ce, nxt, prv, node_r = _node_contacts(c, x.shape[0])
    v, m = np.ascontiguousarray(sim.v), np.ascontiguousarray(sim.mass_kg)
    ut, fn2s = np.zeros((len(cn), 3)), np.zeros_like(x)
    n2s = (x, v, el, nxt, prv, c._r, node_r, m, cn, ce, ut, c.stiffness_N_m, c.tangential_stiffness_N_m,
           c.damping_ratio, 0.3, sim.dt, fn2s)
    _node_to_segment(*n2s)
    res = {"free": [], "loads": [], "closest": [], "contact": [], "n2s": [], "nc": [], "nc_forces": [],
           "nc_search": []}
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
        _node_to_segment(*n2s)
        res["n2s"].append(time.process_time() - t)
        t = time.process_time()
        sim.step(20)
        res["contact"].append((time.process_time() - t) / 20)
        f0, s0 = cnc.force_time_s, cnc.search_time_s
        t = time.process_time()
        nc.step(20)
        res["nc"].append((time.process_time() - t) / 20)
        res["nc_forces"].append((cnc.force_time_s - f0) / 20)
        res["nc_search"].append((cnc.search_time_s - s0) / 20)
    b = {k: min(v) for k, v in res.items()}
    b["nc_forces"], b["nc_search"] = np.mean(res["nc_forces"]), np.mean(res["nc_search"])  # (rebuilds: not every round)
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
    print(f"{'node-chain contact: whole step':<44} {1e3 * b['nc']:>8.2f} {'':>8} {b['nc'] / b['free']:>11.2f}   "
          f"({cnc._n_ent} entries, {cnc.n_active} in contact; dt {nc.dt:.3g} s against {sim.dt:.3g} s)")
    for key, label in (("nc_forces", "  of which entries' forces, scatter (mean)"),
                       ("nc_search", "  of which skin test, rebuilds (mean)")):
        print(f"{label:<44} {1e3 * b[key]:>8.2f} {'':>8} {b[key] / b['free']:>11.2f}")
    print(f"closest points of the pairs in contact only: {b['closest'] * n_act / len(idx) / b['free']:.2f} x the "
          "contact-free step")
    print(f"{'node-to-segment pass (estimate, see above)':<44} {1e3 * b['n2s']:>8.2f} {1e9 * b['n2s'] / len(cn):>8.1f} "
          f"{b['n2s'] / b['free']:>11.2f}   ({len(cn)} (node, partner fibre) contacts, "
          f"{len(cn) / max(n_act, 1):.2f} per pair in contact; ns per contact)")


if __name__ == "__main__":
    main()
