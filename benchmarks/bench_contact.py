"""Contact benchmark: twisted fibre bundles, 10 -> 300 fibres.

Prints tables:
  A. the contact provider alone under a prescribed motion (twist + jitter, rebuilds included):
     candidate pairs, active pairs, time per step, share in the broad phase, scaling per element;
  B. full explicit steps with and without contact (needs the solver core): cost ratio;
  C. the same small bundle (10 rods x 100 elements) in PyElastica's RodRodContact (all element
     pairs, no friction) against this solver, wall time per step;
  R. the pair-list rebuild (``_build_pairs_gaps``) on the ring-spun yarn (the study's model, as in
     ``bench_yarn_tension.py``) of ``--lengths-mm``, after ``--steps`` steps: each ``--code-root``
     (e.g. an export of an older commit and this tree) serial, and parallel where the tree has it,
     in child processes interleaved round by round (best of ``--rounds`` x ``--reps``, wall and CPU
     time), with the phases of this tree's serial rebuild;
  P. the pair kernel (``_pair_forces``, serial and ``_pair_forces_par``) on the same yarn, whole
     and cut after pass 1 and after pass 2 (copies of its source ending there), with OpenMP's
     default (spinning) and passive waiting.

Measured 2026-12-15 (old = a449530 exported with ``git archive``, new = branch cperf; the lead's solver
process(es) running alongside, so one core at most was free):
  R, 08:30 (load 2.8-3.3): serial rebuild 111.7 -> 98.9 ms at 3 mm (57,537 elements), 572 -> 514 ms
  at 15 mm (288,123 elements): 1.11-1.13x; the threaded rebuild 136 / 570 ms (no free core: our
  two threads shared one, CPU = wall). With a free core (07:58, load 1.3; commit 6d16800 of this
  branch against a449530, compared in one process) the threaded rebuild took 57.5 ms at 3 mm and
  300 ms at 15 mm against 110 / 560 ms before: 1.9x. Same list and gaps, bit for bit, in every row.
  P, 08:07 (load 2.1-2.7), 3 mm, pairing "groups": serial 7.6 (pass 1), 14.5 (passes 1+2), 17.9 ms
  (whole); parallel with OpenMP's default waiting 7.0 / 18.1 / 24.6 ms, with OMP_WAIT_POLICY=passive
  6.0 / 13.3 / 18.4 ms: pass 2 (the group minima) is serial and costs as much as pass 1, and the
  default spinning of the idle thread takes the core from it when the machine is shared.
  P, 08:48 (load 1.1-1.2, both cores free): serial 7.7 / 15.0 / 19.6 ms, parallel 3.5 / 10.0 / 12.8 ms
  (default waiting; passive 3.2 / 9.7 / 12.7 ms): 1.5x for the whole kernel, 2.2x for pass 1.
  R, 08:49 (load 1.0-1.2 at 3 mm): old 112.1, new serial 99.7, new parallel 59.0 ms (1.9x old);
  15 mm (load back at 1.9-2.2): old 598 / 586, new serial 614 / 544, parallel 615 / 607 ms in two
  runs: the serial gain at 15 mm is 0.97-1.12x from run to run on the shared machine.

Run:  /work/venv/bin/python benchmarks/bench_contact.py [--quick] [--tables ABC]
      nice /work/venv/bin/python benchmarks/bench_contact.py --tables R --lengths-mm 3,15 \
          --code-root /tmp/old --code-root .
      nice /work/venv/bin/python benchmarks/bench_contact.py --tables P --lengths-mm 3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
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


_YARN_CHILD = r"""
import json, sys, time
import numpy as np
from solver.scene import scene_from_dict
from solver.scenes.yarn_tension import build_tension
from solver.scenes._geometry import scene_geometry
length_um, n_steps, out = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
d = {"name": "bench", "geometry": {"element_length_um": 15,
     "phantom": {"preset": "ring-spun", "seed": 0, "params": {"n_slices": int(round(length_um / 0.81147))}}},
     "load": {"kind": "yarn-tension", "end_rotation": "restricted", "strain": 0.3, "rate_mm_per_min": 100,
              "mass_scaling": 1e9},
     "output": {"history": ["force", "energy"], "frames": 0, "records": 100, "renders": False},
     "solver": {"threads": "serial", "check_every": 50}, "contact": {"friction": 0.3, "pairing": "groups"}}
scene = scene_from_dict(d)
sim = build_tension(scene, scene_geometry(scene)).sim
sim.step(n_steps)
c = sim.providers[0]
np.savez(out, x=np.array(sim.x), v=np.array(sim.v), el=c._el, r=c._r, skin=c._skin, fibre=c._fibre, s_lo=c._s_lo,
         s_hi=c._s_hi, excl=c.exclusion_radii)
if sys.argv[4] == "R":
    print(json.dumps({"elements": int(c._el.shape[0])}))
if sys.argv[4] == "P":  # the pair kernel on this state: serial / parallel, whole and cut after passes 1 and 2
    import inspect, textwrap, os
    from numba import njit
    from solver._kernels import contact as K
    src = textwrap.dedent(inspect.getsource(K._pair_forces.py_func)).split("\n", 1)[1]
    kern = {"whole": (K._pair_forces, K._pair_forces_par)}
    for tag, marker in (("pass 1", "    # --- pass 2"), ("pass 1+2", "    # --- pass 3")):
        ns = dict(K.__dict__)
        exec(src[:src.index(marker)] + "    return 0.0, 0.0, 0.0, 0.0\n", ns)
        kern[tag] = (njit(ns["_pair_forces"]), njit(parallel=True)(ns["_pair_forces"]))
    x, v = np.array(sim.x), np.array(sim.v)
    def args():
        return (x, v, c._el, c._r, c._m, c._pairs, c._g_start, c._g_ent, c._grp_a, c._grp_b, c._g_mark.copy(),
                c._g_sw, c._groups, c._drop,
                c._nbr, c._ut.copy(), c._slip.copy(), c._off, 1.0, 1.0, c.stiffness_N_m, c.tangential_stiffness_N_m,
                c.damping_ratio, c.friction_static, c.friction, sim.dt, c._p_fn.copy(), c._p_ft.copy(), c._p_n.copy(),
                c._p_s.copy(), c._p_t.copy(), c._p_gap.copy(), c._p_fd.copy(), c._g_ref, c._disp_el, c._sigma,
                c._work.copy(), c._slots.copy(), c._smooth, c._p_live.copy())
    for fs, fp in kern.values():
        fs(*args()); fp(*args())
    a = args()
    K._pair_forces(*a)
    res = {}
    for rep in range(int(sys.argv[5])):
        for tag, fns in kern.items():
            for mode, f in zip(("serial", "parallel"), fns):
                b = args()
                t, tc = time.perf_counter(), time.process_time()
                f(*b)
                res.setdefault(tag + "|" + mode, []).append((time.perf_counter() - t, time.process_time() - tc))
    print(json.dumps({"elements": int(c._el.shape[0]), "pairs": int(c.n_pairs), "active": int((a[25] > 0).sum()),
                      "skipped": int((a[30] > 0).sum()), "groups": bool(c._groups),
                      "wall_ms": {k: 1e3 * min(w for w, _ in v) for k, v in res.items()},
                      "cpu_ms": {k: 1e3 * float(np.median([u for _, u in v])) for k, v in res.items()}}))
"""

_REBUILD_CHILD = r"""
import inspect, json, sys, time
import numpy as np
import numba
from solver._kernels import contact as K
d = np.load(sys.argv[1])
args = (d["x"], d["el"], d["r"], float(d["skin"]), d["fibre"], d["s_lo"], d["s_hi"], float(d["excl"]))
n_rep = int(sys.argv[2])
nt = numba.get_num_threads()
confs = {"serial": lambda: K._build_pairs_gaps(*args)}
if len(inspect.signature(K._build_pairs_gaps.py_func).parameters) > 9:  # a tree with the threaded rebuild
    def par():
        with numba.parallel_chunksize(1):
            return K._build_pairs_gaps(*args, 2, 8 * nt, True, 12, nt)
    confs["parallel"] = par
phases = {}
try:  # this tree's phases (serial)
    from solver._kernels import contact_broad as B
    n_el = args[1].shape[0]
    def run_phases():
        T = [time.perf_counter()]
        lo, hi = np.empty((n_el, 3)), np.empty((n_el, 3))
        h_max, x_abs = B._element_boxes(args[0], args[1], args[2], args[3], lo, hi)
        h = B._extent_quantile(lo, hi, h_max, B._OVERSIZE_FRAC)
        gmin, cs, dims = B._cell_grid(lo, hi, h, 2)
        T.append(time.perf_counter())
        keys, start, sbox, sseg, sint = B._sort_into_cells(args[0], args[1], args[2], args[4], args[5], args[6], lo, hi,
                                                           gmin, cs, dims, 2, h, args[3])
        T.append(time.perf_counter())
        cap = np.array([12 * n_el + 16]); base = np.array([0, cap[0]]); cn = np.zeros(1, np.int64)
        pa, pb, pg = np.empty(cap[0], np.int64), np.empty(cap[0], np.int64), np.empty(cap[0])
        B._scan_chunks(np.array([0, n_el]), np.ones(1, np.bool_), args[7], 64 * 2.2e-16 * x_abs, 2, dims, cs,
                       h_max, keys, start, sbox, sseg, sint, pa, pb, pg, base, cap, cn, np.empty(0, np.int64),
                       np.empty(0, np.bool_))
        T.append(time.perf_counter())
        B._sort_pairs(np.array([0, n_el]), base, cn, pa, pb, pg, n_el)
        T.append(time.perf_counter())
        return np.diff(T), int((sint[:, 4] != 0).sum())
    run_phases()
    ph = [run_phases() for _ in range(n_rep)]
    phases = {k: 1e3 * float(min(p[0][i] for p in ph)) for i, k in enumerate(("boxes+grid", "cell sort", "search",
                                                                               "pair sort"))}
    phases["oversize"] = ph[0][1]
except (ImportError, AttributeError):
    pass
out = {}
for name, f in confs.items():
    p, g = f()
    ts = []
    for _ in range(n_rep):
        t, tc = time.perf_counter(), time.process_time()
        f()
        ts.append((time.perf_counter() - t, time.process_time() - tc))
    out[name] = {"wall_ms": 1e3 * min(w for w, _ in ts), "cpu_ms": 1e3 * min(c for _, c in ts), "pairs": int(len(p)),
                 "digest": float(np.sum(p[:, 0] * 1.0 + p[:, 1] * 0.5) + np.sum(g) * 1e6)}
print(json.dumps({"confs": out, "phases": phases, "threads": nt}))
"""


def _child(code: str, argv: list, root: Path, env: dict | None = None) -> dict:
    p = subprocess.run([sys.executable, "-c", code, *map(str, argv)], cwd=root, capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(root), **(env or {})})
    if p.returncode != 0:
        raise RuntimeError(p.stderr[-3000:])
    return json.loads(p.stdout.strip().splitlines()[-1])


def _uptime() -> str:
    try:
        return "load " + " ".join(open("/proc/loadavg").read().split()[:3])
    except OSError:
        return "load ?"


def table_r(lengths_mm, steps, roots, rounds, reps, tmp):
    """Pair-list rebuild per code root, serial and parallel, interleaved round by round."""
    here = Path(__file__).resolve().parents[1]
    print(f"\nR. pair-list rebuild (_build_pairs_gaps), ring-spun yarn after {steps} steps; best of {rounds} rounds x "
          f"{reps} (each round: every code root in turn, a child process each)")
    print(f"{'mm':>4} {'elements':>9} {'pairs':>9} {'code':>14} {'mode':>9} {'wall ms':>9} {'cpu ms':>9} "
          f"{'first/this':>10} {'same list':>9}  load at start / end")
    for L in lengths_mm:
        npz = os.path.join(tmp, f"yarn_{L:g}mm.npz")
        _child(_YARN_CHILD, [L * 1e3, steps, npz, "R", 0], here)
        best: dict = {}
        load0 = _uptime()
        for _ in range(rounds):
            for root in roots:
                r = _child(_REBUILD_CHILD, [npz, reps], root)
                for mode, v in r["confs"].items():
                    b = best.setdefault((root, mode), dict(v, phases=r["phases"]))
                    b["wall_ms"] = min(b["wall_ms"], v["wall_ms"])
                    b["cpu_ms"] = min(b["cpu_ms"], v["cpu_ms"])
        n_el = int(np.load(npz)["el"].shape[0])
        ref = best[(roots[0], "serial")]
        for (root, mode), v in best.items():
            print(f"{L:>4g} {n_el:>9} {v['pairs']:>9} {root.name:>14} {mode:>9} {v['wall_ms']:>9.1f} {v['cpu_ms']:>9.1f} "
                  f"{ref['wall_ms'] / v['wall_ms']:>10.2f} {str(v['digest'] == ref['digest']):>9}  {load0} / {_uptime()}")
        for (root, mode), v in best.items():
            if mode == "serial" and v["phases"]:
                ph = v["phases"]
                print(f"     phases of {root.name} serial (ms): " + ", ".join(
                    f"{k} {ph[k]:.1f}" for k in ("boxes+grid", "cell sort", "search", "pair sort"))
                      + f"; {ph['oversize']} oversize elements")


def table_p(lengths_mm, steps, reps):
    """The pair kernel serial / parallel, whole and cut after passes 1 and 2, both OpenMP wait policies."""
    here = Path(__file__).resolve().parents[1]
    print(f"\nP. pair kernel on the ring-spun yarn after {steps} steps (best wall of {reps}, median CPU, ms; "
          "'pass 1+2' = the kernel cut before pass 3)")
    print(f"{'mm':>4} {'elements':>9} {'pairs':>9} {'active':>7} {'OMP wait':>8} {'part':>9} {'serial wall':>11} "
          f"{'par wall':>9} {'serial cpu':>10} {'par cpu':>8} {'par/serial':>10}  load")
    with tempfile.TemporaryDirectory() as tmp:
        for L in lengths_mm:
            for policy in ("default", "passive"):
                env = {} if policy == "default" else {"OMP_WAIT_POLICY": "passive"}
                load = _uptime()
                r = _child(_YARN_CHILD, [L * 1e3, steps, os.path.join(tmp, "y.npz"), "P", reps], here, env)
                w, c = r["wall_ms"], r["cpu_ms"]
                for part in ("pass 1", "pass 1+2", "whole"):
                    s_, p_ = w[part + "|serial"], w[part + "|parallel"]
                    print(f"{L:>4g} {r['elements']:>9} {r['pairs']:>9} {r['active']:>7} {policy:>8} {part:>9} {s_:>11.2f} "
                          f"{p_:>9.2f} {c[part + '|serial']:>10.2f} {c[part + '|parallel']:>8.2f} {p_ / s_:>10.2f}  "
                          f"{load} / {_uptime()}")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--tables", default="ABC")
    ap.add_argument("--pairing", default="nodes", choices=("nodes", "groups"), help="table B contact pairing")
    ap.add_argument("--lengths-mm", default="3", help="tables R, P: ring-spun yarn lengths (mm), comma-separated")
    ap.add_argument("--steps", type=int, default=300, help="tables R, P: steps run before the measurement")
    ap.add_argument("--code-root", action="append", default=None,
                    help="table R: source tree(s) to compare (default this one); the first is the reference")
    ap.add_argument("--rounds", type=int, default=3, help="table R: interleaved rounds")
    ap.add_argument("--reps", type=int, default=3, help="tables R, P: repetitions per round / child")
    args = ap.parse_args(argv)
    lengths = [float(v) for v in args.lengths_mm.split(",") if v.strip()]
    sizes = [10, 30, 100] if args.quick else [10, 30, 100, 300]
    if "A" in args.tables:
        table_a(sizes, 50, 200 if args.quick else 500)
    if "B" in args.tables:
        table_b(sizes, 50, 100 if args.quick else 300, pairing=args.pairing)
    if "C" in args.tables:
        table_c(n_steps=20 if args.quick else 60)
    if "R" in args.tables:
        roots = [Path(r).resolve() for r in (args.code_root or [str(Path(__file__).resolve().parents[1])])]
        with tempfile.TemporaryDirectory() as tmp:
            table_r(lengths, args.steps, roots, args.rounds, args.reps, tmp)
    if "P" in args.tables:
        table_p(lengths, args.steps, args.reps * 5)


if __name__ == "__main__":
    main()
