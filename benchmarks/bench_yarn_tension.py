"""Benchmark: yarn tension (seed 000 set-up) at the study's scale, measured, with smaller sizes alongside.

The model is the real one: the ``ring-spun`` phantom preset (the study's yarn: 29.53 tex PET,
7.04 turns/cm, ≈ 270 fibres in the cross-section, staple fibres) at a length of 15 mm
(``n_slices`` = 15 mm / 0.81147 μm), 15 μm elements, μ = 0.3, restricted end rotation,
100 mm/min to 30 % strain at the study's mass scaling 1e9. Each size is built (phantom → beam
model, timed), then ``--steps`` steps are run after a short warm-up, in a child process each
(peak memory = its RSS):

- costs are the child's CPU time (``time.process_time``: on a shared, overloaded machine the
  wall time is mostly waiting), split by the contact timers' share of the wall time;
- with contact: total cost per step, split into the contact search (the per-step skin test),
  the contact pair forces, and the rest (beams, time integration, bookkeeping); pair-list
  rebuilds are rare in the first steps, so three are forced and timed and their number to 30 %
  is 0.335 L / (skin / 2), counted on complete 1 mm runs (134 rebuilds at the default 5 μm
  skin, 67 at 10 μm);
- beams only (same geometry, no ``[contact]``): the beam and integrator cost on its own;
- the stable step dt, with the limits behind it (all times the safety factor): the axial one
  of the shortest element (L·√(ρ·ms/E)), the beams' (axial, bending, torsion, shear–rotation)
  and the contact penalty's, so one sees what sets dt, the number of steps to
  30 % strain (t_end / dt) and the projected wall time = steps × cost per step;
- the energy-balance error and the kinetic/internal energy ratio at the last step run.

``--rotary-inertia-scaling``, ``--skin-um`` (contact Verlet skin) and ``--penalty-scale`` are the
scene-level levers; pass several values to compare them in one run (interleaved, same load).

Measured 2026-12-15 (load ≈ 2, CPU time = wall at 15 mm): 15 mm, 381 fibre pieces, 288,123
elements, peak 1.18 GB; dt 1.02e-4 s set by the contact penalty (beams 1.55e-4 s, axial-limited,
so rotary-inertia scaling cannot help); 26,553 steps to 30 %; 131 ms per step (pair forces 94,
beams and the rest 33, skin test 4.5) and ≈ 2,000 pair-list rebuilds of 2.0 s: projected 126 min
(beams alone 9.6 min). Skin 2.5 / 5 / 10 μm at 3 mm: 6.5 / 4.8 / 6.7 min, the default 5 μm is
the cheapest; penalty_scale 0.4 (beam-limited dt) went unstable after 850 steps on the 1 mm
yarn; parallel kernels gave no gain on the shared machine. Check of the projection: the complete
1 mm run to 30 % took 1,779 steps, 134 rebuilds and 44.6 s CPU (0.74 min); projected 0.7 min.

Measured 2026-12-15 06:37-06:44 (load ≈ 1-1.8; old = 827f861, new = the relative skin test and the
cheaper rebuild, interleaved with ``--code-root``): rebuild CPU time (counted in the runs on to 30 %)
106 → 46 ms at 1 mm (19,111 elements), 353 → 150 ms at 3 mm, and 3 forced 1,954 → 812 ms at 15 mm
(288,123 elements): 2.3-2.4x. The number of rebuilds is about unchanged (1 mm to 30 %: 136 → 135;
3 mm: 160 → 157 in the 2,320 steps both codes ran before the energy check stopped them at 13 %
strain): the skin is used up by relative motion of neighbouring fibres (KE/U ≈ 1.2: the run is
dynamic; free fibre ends move ~0.3 μm per step), not by the stretch, which the affine test removes.
15 mm, rebuilds projected at the 1 mm rate (0.0756 per step, ``--rebuilds-per-step 0.0756``): 115 → 74
min (2,007 rebuilds of 1.95 → 0.81 s; per step 112 → 106 ms, skin test 4.6 → 9.4 ms, pair forces
81 → 73 ms: within the run-to-run noise); after the affine fit was made lazy (only once the
translations fail), a second run (06:49-06:54, load ≈ 0.2-0.8): 103 → 76 min (rebuilds 1.73 → 0.88 s,
per step 102 → 105 ms, skin test 4.2 → 7.5 ms, pair forces 74.5 → 73.8 ms).

Measured 2026-12-15 09:14-09:19 (load ≈ 1, interleaved; old = a449530, new = the soft group minimum
and the faster broad phase; ``--lengths-mm 15 --steps 100 --rebuilds-per-step 0.0853``, the rate of the
complete 3 mm run below): 103.0 → 89.7 ms per step, rebuild 956 → 874 ms, projected 81.7 → 72.7 min.
That projection is too low: at 100 mm/min the strain rate falls as 1 / length, so in steps 20-120
the 15 mm yarn has hardly compacted and few pairs act. ``--full`` on 3 mm (to 30 %, the whole range
of compaction) is the better basis for the cost per element-step (see the closing notes).
The 3 mm yarn to 30 % with the soft minimum: complete, 5,333 steps, 455 rebuilds, energy error
1.08 %; the old code stopped at 13.2 % strain on the energy check.

Latest, 2026-12-25 (``--lengths-mm 15 --full --steps 50 --max-minutes 55``, alone on the machine,
then the same with ``--code-root`` on 06d3c8b): the complete 15 mm run to 30 % in **22.13 min**
wall (41.43 min CPU) against 24.26 (42.78) for 06d3c8b, 17,406 steps, 1,385 rebuilds, force at
30 % 32.794 N, energy error 9.96e-6, peak 1,260 MB (with the kernels' compile: a stale numba cache;
docs/solver.md, "Threads in the skin test").

Usage::

    nice python benchmarks/bench_yarn_tension.py                      # 1, 3 and 15 mm, 200 steps
    nice python benchmarks/bench_yarn_tension.py --lengths-mm 1 --steps 100
    nice python benchmarks/bench_yarn_tension.py --lengths-mm 15 --skin-um 2.5,5,10
    python benchmarks/bench_yarn_tension.py --lengths-mm 3 --full --contact-threads parallel   # idle cores
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import json, math, sys, time, resource
import numpy as np
REBUILD_TRAVEL = 0.335
from solver.scene import scene_from_dict
from solver.scenes.yarn_tension import build_tension
from solver.scenes._geometry import scene_geometry
from solver.elements import element_stable_dt
length_um, n_steps, mu, rs, skin, pen = (float(sys.argv[1]), int(sys.argv[2]), sys.argv[3], float(sys.argv[4]),
                                         sys.argv[5], float(sys.argv[6]))
contact_threads = sys.argv[9]
max_min = float(sys.argv[10]) if len(sys.argv) > 10 else math.inf  # wall-time cap of the run on to 30 %
pairing = sys.argv[11] if len(sys.argv) > 11 else "default"
sides = sys.argv[12] if len(sys.argv) > 12 else "default"
d = {"name": "bench", "geometry": {"element_length_um": 15,
     "phantom": {"preset": "ring-spun", "seed": 0, "params": {"n_slices": int(round(length_um / 0.81147))}}},
     "load": {"kind": "yarn-tension", "end_rotation": "restricted", "strain": 0.3, "rate_mm_per_min": 100,
              "mass_scaling": 1e9},
     "output": {"history": ["force", "energy"], "frames": 0, "records": 100, "renders": False},
     "solver": {"threads": sys.argv[7], "check_every": 50, "rotary_inertia_scaling": rs}}
if mu != "none":
    d["contact"] = {"friction": float(mu), "penalty_scale": pen}
    if contact_threads != "default":
        d["contact"]["threads"] = contact_threads
    if skin != "default":
        d["contact"]["skin_um"] = float(skin)
    if pairing != "default":
        d["contact"]["pairing"] = pairing
    if sides != "default":
        d["contact"]["sides"] = sides
t0 = time.perf_counter()
scene = scene_from_dict(d)
geo = scene_geometry(scene)
t_geo = time.perf_counter() - t0
case = build_tension(scene, geo)
sim = case.sim
sim.end_time_s = case.t_end_s  # (the energy guard's projection, as in `solver run`)
t_build = time.perf_counter() - t0
c = sim.providers[0] if sim.providers else None
warm = 20
sim.step(warm)
n_rb_warm = int(c.n_rebuilds) if c is not None else 0
if c is not None:
    c.search_time_s = c.force_time_s = 0.0
t, tc = time.perf_counter(), time.process_time()
sim.step(n_steps)
w, wc = time.perf_counter() - t, time.process_time() - tc
e = sim.energies()
t_search, t_force = (c.search_time_s, c.force_time_s) if c is not None else (0.0, 0.0)  # (the window's)
# a pair-list rebuild (the broad phase) rarely happens in the first steps; time three forced ones
rebuild_s, skin_m, n_rb0 = 0.0, 0.0, 0
if c is not None:
    skin_m = float(c._skin)
    n_rb0 = int(c.n_rebuilds) - n_rb_warm
    xr = np.array(sim.x)
    if getattr(c, "_perm_n", None) is not None:  # (the node-chain contact's own memory order)
        xr = np.ascontiguousarray(xr[c._perm_n])
    t = time.process_time()
    for _ in range(3):
        c._rebuild(xr)
    rebuild_s = (time.process_time() - t) / 3
full = {}
if sys.argv[8] == "full" and c is not None:  # on to 30 %: count and time the real rebuilds
    rb_cpu = [0.0]
    inner = c._rebuild
    def _timed(x, *a, **kw):
        t = time.process_time()
        inner(x, *a, **kw)
        rb_cpu[0] += time.process_time() - t
    c._rebuild = _timed
    n0, tc0, tw0 = int(c.n_rebuilds), time.process_time(), time.perf_counter()
    k, stop = 0, ""
    try:
        while sim.t < case.t_end_s:
            sim.step(100)
            k += 100
            if k % 1000 == 0:  # progress on stderr (the parent passes it on as it comes)
                eg = sim.energies()
                print(f"progress strain {case.strain_of_t(sim.t):.4f} steps {warm + n_steps + k} "
                      f"wall_min {(time.perf_counter() - tw0 + w) / 60:.2f} cpu_min {(time.process_time() - tc0 + wc) / 60:.2f} "
                      f"rebuilds {int(c.n_rebuilds)} partial {int(getattr(c, 'n_partial_rebuilds', 0))} "
                      f"pairs {c.n_pairs} active {c.n_active} force_N {case.history_row()['force_N']:.3f} energy_err {eg['energy_balance_error']:.3e} "
                      f"dt_safety {sim.dt_safety:.3g} projected_err {sim.projected_energy_balance_error:.3g}",
                      file=sys.stderr, flush=True)
            if time.perf_counter() - tw0 > 60.0 * max_min:
                stop = f"wall-time cap of {max_min:g} min"
                break
    except Exception as err:  # a solver stop (e.g. the energy check): report the run up to it
        stop = str(err).split(":")[0][:60]
    # all rebuilds from t = 0 (not the first build nor the 3 forced ones) over all steps; the
    # forced ones (above) sit between the window and this run
    full = {"full_steps": warm + n_steps + k, "full_rebuilds": n_rb_warm - 1 + n_rb0 + int(c.n_rebuilds) - n0,
            "full_cpu_s": time.process_time() - tc0 + wc, "full_wall_s": time.perf_counter() - tw0 + w, "full_rebuild_cpu_s": rb_cpu[0],
            "full_rebuilds_timed": int(c.n_rebuilds) - n0, "full_strain": case.strain_of_t(sim.t), "full_stop": stop,
            "full_partial": int(getattr(c, "n_partial_rebuilds", 0)), "full_dt_safety": sim.dt_safety,
            "full_guard_reductions": sim.dt_safety_reductions}
    e_end = sim.energies()
    full.update(full_energy_err=e_end["energy_balance_error"], full_ke_ratio=e_end["kinetic_internal_ratio"],
                full_force_N=float(case.history_row()["force_N"]),
                full_rss_MB=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    del c._rebuild
ms = sim.mass_scaling if hasattr(sim, "mass_scaling") else 1e9
mat = sim.system.material
dt_ax = float(np.min(sim.system.rest_length_m)) * math.sqrt(1e9 * mat.density_kg_m3 / mat.E1_Pa)
dt_beam = float(element_stable_dt(sim.system, 1e9, rs).min())
dt_contact = float(c.stable_dt()) if c is not None else math.inf
print(json.dumps({"elements": int(sim.system.n_elements), "fibres": int(geo.n_fibres), "length_mm": geo.length_m * 1e3,
                  "t_geometry_s": t_geo, "t_build_s": t_build, "steps": n_steps, "dt_s": sim.dt, "dt_axial_s": dt_ax * sim.dt_safety,
                  "dt_beam_s": dt_beam * sim.dt_safety, "dt_contact_s": dt_contact * sim.dt_safety,
                  "t_end_s": case.t_end_s, "wall_us_step": w / n_steps * 1e6, "us_step": wc / n_steps * 1e6,
                  "wall_fraction_search": (t_search / w) if c else 0.0,
                  "wall_fraction_force": (t_force / w) if c else 0.0,
                  "pairs": int(c.n_pairs) if c else 0,
                  "energy_err": e["energy_balance_error"], "ke_ratio": e["kinetic_internal_ratio"],
                  "strain_reached": case.strain_of_t(sim.t), "rebuild_s": rebuild_s, "skin_m": skin_m,
                  "rebuilds_in_window": n_rb0,
                  # rebuilds to 30 %: one each time a node moved skin / 2 relative to the common
                  # translation; counted on complete 1 mm runs to 30 %: 134 at skin 5 μm, 67 at
                  # 10 μm, i.e. 0.335 L / (skin / 2) (the stretch's 0.15 L at the ends, plus the
                  # yarn's contraction and twist)
                  "rebuilds_30": (REBUILD_TRAVEL * geo.length_m / (0.5 * skin_m)) if skin_m > 0 else 0.0,
                  "rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, **full}))
"""


def measure(length_um: float, steps: int, mu: str, rs: float = 1.0, skin: str = "default", pen: float = 1.0,
            threads: str = "auto", full: bool = False, root: Path = ROOT, contact_threads: str = "default",
            max_minutes: float = math.inf, pairing: str = "default", sides: str = "default") -> dict:
    """Build the ring-spun yarn of ``length_um`` and time ``steps`` steps in a child process
    (``full``: then run on to 30 % strain, counting and timing the pair-list rebuilds), with the
    code of ``root``."""
    env = {**os.environ, "PYTHONPATH": str(root)}
    p = subprocess.Popen([sys.executable, "-c", _CHILD, str(length_um), str(steps), mu, str(rs), skin, str(pen),
                          threads, "full" if full else "window", contact_threads, str(max_minutes), pairing, sides],
                         cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err = []
    for line in p.stderr:  # the run's progress lines, passed on as they come (stdout: one JSON line at the end)
        err.append(line)
        if line.startswith("progress "):
            print("  " + line.rstrip(), file=sys.stderr, flush=True)
    out = p.stdout.read()
    if p.wait() != 0:
        raise RuntimeError("".join(err)[-3000:])
    r = json.loads(out.strip().splitlines()[-1])
    # CPU time of the child (robust on a shared machine); the contact's own timers are wall
    # clock, so their share of the window's wall time splits the CPU time
    r["search_us"] = r["us_step"] * r["wall_fraction_search"]
    r["force_us"] = r["us_step"] * r["wall_fraction_force"]
    return r


def _floats(s: str) -> list[float]:
    return [float(v) for v in s.split(",") if v.strip()]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lengths-mm", default="1,3,15", help="yarn lengths (mm), comma-separated (default 1,3,15)")
    ap.add_argument("--steps", type=int, default=200, help="steps timed per size (after 20 warm-up steps)")
    ap.add_argument("--mu", default="0.3", help="friction coefficient (default 0.3)")
    ap.add_argument("--rotary-inertia-scaling", default="1", help="values to compare, comma-separated (default 1)")
    ap.add_argument("--skin-um", default="default", help="contact Verlet skin values (μm) to compare, or 'default'")
    ap.add_argument("--penalty-scale", default="1", help="contact penalty_scale values to compare (default 1)")
    ap.add_argument("--threads", default="auto", choices=("auto", "serial", "parallel"),
                    help="[solver] threads of the beams (default auto, the scene default: on the numba threads "
                         "where the contact runs its kernels on them; with threads read the wall columns)")
    ap.add_argument("--contact-threads", default="default", choices=("default", "serial", "rebuild", "parallel"),
                    help="[contact] threads (default: the scene default, auto: threads from 2,000 elements); the "
                         "cost columns are CPU time, so with threads read the wall columns (wall/cpu, wall min)")
    ap.add_argument("--full", action="store_true",
                    help="run each contact case on to 30 %% strain: measured rebuild count, rebuild time and CPU "
                         "time (columns rb meas, rb ms meas, full min); the projection then uses the measured "
                         "rebuilds per step")
    ap.add_argument("--max-minutes", type=float, default=math.inf,
                    help="with --full: stop the run on to 30 %% after this many minutes of wall time and report "
                         "it up to there (the strain reached; progress every 1,000 steps on stderr)")
    ap.add_argument("--rebuilds-per-step", type=float, default=None,
                    help="project the rebuilds to 30 %% as this rate × steps (e.g. measured by --full on a shorter "
                         "yarn) instead of 0.335 L / (skin/2)")
    ap.add_argument("--pairing", default="default",
                    help="[contact] pairing values to compare, comma-separated: groups, nodes, "
                         "node-chain (default: the scene default, \"auto\": node-chain)")
    ap.add_argument("--sides", default="default",
                    help="[contact] sides values to compare, comma-separated: auto, one, both (default: the "
                         "scene default, \"auto\": one side in this yarn)")
    ap.add_argument("--code-root", action="append", default=None,
                    help="source tree(s) to benchmark (default this one); several: interleaved, one row each")
    args = ap.parse_args(argv)
    roots = [Path(r).resolve() for r in (args.code_root or [str(ROOT)])]
    lengths = _floats(args.lengths_mm)
    rss = _floats(args.rotary_inertia_scaling)
    skins = [s.strip() for s in args.skin_um.split(",")]
    pens = _floats(args.penalty_scale)
    pairings = [p.strip() for p in args.pairing.split(",")]
    sides_list = [v.strip() for v in args.sides.split(",")]
    print(f"ring-spun phantom, 15 μm elements, 100 mm/min to 30 %, mass scaling 1e9, μ = {args.mu}, restricted, "
          f"{args.threads} kernels; {args.steps} steps timed after 20 (CPU time of the process, 'us' = μs per step); "
          "projected = steps to 30 % × cost per step + rebuilds")
    head = (f"{'mm':>5} {'fibres':>6} {'elements':>8} {'build_s':>7} {'rot.sc':>6} {'skin':>7} {'pen':>4} {'dt_s':>9} "
            f"{'dt_ax_s':>9} {'dt_beam':>9} {'dt_cont':>9} {'steps30%':>9} {'beams us':>9} {'search us':>9} {'pairs us':>9} {'rest us':>8} "
            f"{'total us':>9} {'rebuild ms':>10} {'rebuilds':>8} {'proj min':>8} {'beams min':>9} {'peak MB':>7} {'E err':>8} {'KE/U':>7} {'wall/cpu':>6} {'wall min':>9}"
            f" {'rb meas':>7} {'partial':>7} {'rb ms meas':>10} {'full min':>8} {'full wall':>9} {'code':>12} {'pairing':>10}")
    print(head)
    for L in lengths:
        for rs in rss:
            b = measure(L * 1e3, args.steps, "none", rs, threads=args.threads, root=roots[0])
            for skin, pen, root, pairing, sides in [(sk, pe, ro, pa, si) for sk in skins for pe in pens for ro in roots
                                                    for pa in pairings for si in sides_list]:
                c = (measure(L * 1e3, args.steps, args.mu, rs, skin, pen, args.threads, args.full, root,
                             args.contact_threads, args.max_minutes, pairing, sides)
                     if args.mu != "none" else b)
                n30 = c["t_end_s"] / c["dt_s"]
                if "full_rebuilds" in c:
                    c["rebuilds_30"] = c["full_rebuilds"] / max(c["full_steps"], 1) * n30
                elif args.rebuilds_per_step is not None:
                    c["rebuilds_30"] = args.rebuilds_per_step * n30
                # the window's rebuilds (if any) are counted with the projected ones, not per step
                win_rb_us = c["rebuilds_in_window"] * c["rebuild_s"] * 1e6 / c["steps"]
                search = max(c["search_us"] - win_rb_us, 0.0)
                per_step = c["us_step"] - (c["search_us"] - search)
                rest = per_step - search - c["force_us"]
                proj_s = n30 * per_step * 1e-6 + c["rebuilds_30"] * c["rebuild_s"]
                beams_min = b["t_end_s"] / b["dt_s"] * b["us_step"] * 1e-6 / 60
                print(f"{c['length_mm']:>5.2f} {c['fibres']:>6} {c['elements']:>8} {c['t_build_s']:>7.1f} {rs:>6g} "
                      f"{skin:>7} {pen:>4g} {c['dt_s']:>9.3g} {c['dt_axial_s']:>9.3g} {c['dt_beam_s']:>9.3g} "
                      f"{c['dt_contact_s']:>9.3g} {n30:>9,.0f} {b['us_step']:>9.0f} {search:>9.0f} "
                      f"{c['force_us']:>9.0f} {rest:>8.0f} {per_step:>9.0f} {c['rebuild_s'] * 1e3:>10.1f} "
                      f"{c['rebuilds_30']:>8.0f} {proj_s / 60:>8.1f} {beams_min:>9.1f} {c['rss_MB']:>7.0f} "
                      f"{c['energy_err']:>8.2e} {c['ke_ratio']:>7.3g} "
                      f"{c['wall_us_step'] / max(c['us_step'], 1e-9):>6.2f} "
                      f"{(n30 * c['wall_us_step'] * 1e-6 + c['rebuilds_30'] * c['rebuild_s']) / 60:>9.1f}"
                      + (f" {c['full_rebuilds']:>7} {c.get('full_partial', 0):>7}"
                         f" {c['full_rebuild_cpu_s'] / max(c['full_rebuilds'], 1) * 1e3:>10.1f}"
                         f" {c['full_cpu_s'] / 60:>8.2f} {c['full_wall_s'] / 60:>9.2f}" if "full_rebuilds" in c
                         else f" {'-':>7} {'-':>7} {'-':>10} {'-':>8} {'-':>9}")
                      + f" {root.name:>12} {pairing + ('' if sides == 'default' else '/' + sides):>10}"
                      + (f"  (at the end: strain {c['full_strain']:.3f}, force {c.get('full_force_N', float('nan')):.3f} N, "
                         f"energy error {c['full_energy_err']:.2e}, "
                         f"KE/U {c['full_ke_ratio']:.3g}, peak {c['full_rss_MB']:.0f} MB)" if "full_energy_err" in c else "")
                      + (f"  (run to 30 % stopped at strain {c['full_strain']:.3f}, step {c['full_steps']}: "
                         f"{c['full_stop']})" if c.get("full_stop") else ""), flush=True)
    print("rest us = total − contact search − contact pair forces (beams, integration, bookkeeping); beams us = "
          "the same geometry without contact; search us = the per-step skin test (+ rebuilds in the window); "
          "rebuilds = pair-list rebuilds to 30 % (0.335 L / (skin/2), counted on complete 1 mm runs), each "
          "costing 'rebuild ms' (3 forced, timed); proj min = steps30% × total us + rebuilds × rebuild ms; "
          "with --full: rebuilds = measured per step × steps30%, rb meas / rb ms meas = rebuilds counted (partial: how many of them partial) and their "
          "mean CPU time in the run on to 30 % (after the window), full min = CPU time of the window and the run on to 30 % (not the build, the warm-up or the 3 forced rebuilds); a run stopped by the solver counts up to its stop")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
