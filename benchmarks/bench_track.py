"""Tracker benchmarks: error against run time over the knobs, peers, noise, voxel size, scaling.

Prints tables (accuracy by :func:`ct2fibre.track.score.score_tracks` against the
phantom's truth; run time wall clock and CPU; throughput in MVoxel/s):

  A. knobs at default parameters on a ring-spun crop: angular sampling 2.5/5/10°, cylinder
     length, search-cone length/angle, orientation search, candidate strategy;
  B. peers on the same phantoms: this tracker, the slice-to-slice nearest-neighbour baseline
     (motion prediction) and ``fibretracker`` (PyPI, if installed);
  C. accuracy against noise (SNR sweep) on the tiny phantom;
  D. accuracy against voxel size (fibre diameter 4-14 px);
  E. run time and peak memory against volume size (linear cost), streamed in slabs;
  F. free fibre ends on a staple-heavy ring-spun crop (300 μm staples: ~300 free ends);
  G. fibres cut by the x-y faces (a crop narrower than the yarn).

Run from the repository root (keep it short on a shared machine)::

    nice /work/venv/bin/python benchmarks/bench_track.py --quick          # all parts, small crops
    nice /work/venv/bin/python benchmarks/bench_track.py --part B --slices 300
    nice /work/venv/bin/python benchmarks/bench_track.py --part B --quick --repeat 3   # min of 3, interleaved

Truth fibres shorter than the ``min_length_um`` used are scored separately
("long" columns) since the tracker drops them by design.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ct2fibre.phantom import make_phantom  # noqa: E402
from ct2fibre.track import TrackParams, TrackWarning, track_fibres  # noqa: E402
from ct2fibre.track.baseline import track_nearest_neighbour  # noqa: E402
from ct2fibre.track.score import score_tracks  # noqa: E402
from ct2fibre._shared.types import Fibre  # noqa: E402

warnings.simplefilter("ignore", TrackWarning)

HDR = (f"{'case':<28} {'recall':>6} {'prec':>6} {'RMS um':>7} {'RMS vx':>6} {'compl':>6} {'frag':>5} "
       f"{'merg':>4} {'ends':>5} {'long rec':>8} {'long cmp':>8} {'wall s':>7} {'cpu s':>6} {'MVx/s':>6}")


def _bounds(ph):
    Z, Y, X = ph.volume.shape
    v = ph.voxel_um
    return ((0, X * v), (0, Y * v), (0, Z * v))


def row(name, ph, tracks, wall, cpu, min_length_um):
    s = score_tracks(tracks, ph.fibres, bounds_um=_bounds(ph))
    long_truth = [f for f in ph.fibres if f.curved_length_um >= min_length_um]
    sl = score_tracks(tracks, long_truth) if long_truth else s
    mv = ph.volume.size / wall / 1e6
    ends = f"{s.free_ends_found:.2f}" if np.isfinite(s.free_ends_found) else "  -"
    print(f"{name:<28} {s.recall:6.3f} {s.precision:6.3f} {s.rms_um:7.3f} {s.rms_um / ph.voxel_um:6.3f} "
          f"{s.completeness:6.3f} {s.fragmentation:5.2f} {s.merges:4d} {ends:>5} {sl.recall:8.3f} "
          f"{sl.completeness:8.3f} {wall:7.2f} {cpu:6.2f} {mv:6.2f}", flush=True)
    return s


def timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def ours(ph, params):
    res, wall, cpu = timed(lambda: track_fibres(ph.volume, voxel_um=ph.voxel_um, params=params))
    return res.fibres, wall, cpu


def warm_up():
    ph = make_phantom("tiny", seed=9, n_slices=40)
    for p in (TrackParams(min_length_um=10), TrackParams(min_length_um=10, orientation_search="coarse-to-fine")):
        track_fibres(ph.volume, voxel_um=ph.voxel_um, params=p)


def part_a(args):
    print(f"\nA. knobs (ring-spun crop {args.slices} slices x {args.width}^2 px, seed 1; min_length_um "
          f"{args.min_length:g}; others at the study's defaults)")
    ph = make_phantom("ring-spun", seed=1, n_slices=args.slices, width_px=args.width, height_px=args.width)
    base = TrackParams(min_length_um=args.min_length)
    cases = [("default", {})]
    cases += [(f"angular_sampling {a:g} deg", {"angular_sampling_deg": a}) for a in (2.5, 10.0)]
    cases += [(f"cylinder_length {c:g} um", {"cylinder_length_um": c}) for c in (10.0, 30.0)]
    cases += [(f"search_cone_length {c:g} um", {"search_cone_length_um": c}) for c in (15.0, 45.0)]
    cases += [(f"search_cone_angle {c:g} deg", {"search_cone_angle_deg": c}) for c in (10.0, 30.0)]
    cases += [("exhaustive orientations", {"orientation_search": "exhaustive"})]  # no prior, every orientation
    cases += [("orientation_cone 20 deg", {"orientation_cone_deg": 20.0})]
    if args.dense:
        cases += [("candidates dense", {"candidates": "dense"})]
    print(HDR)
    for name, kw in cases:
        tracks, wall, cpu = ours(ph, base.replace(**kw))
        row(name, ph, tracks, wall, cpu, args.min_length)


def _fibretracker(ph, min_length_um):
    from fibretracker.models import tracker as ftt  # noqa: PLC0415

    v = ph.volume.astype(np.float32)
    lo, hi = np.percentile(v, [0.5, 99.5])
    v = np.clip((v - lo) / (hi - lo), 0, 1)
    r_px = 5.0 / ph.voxel_um  # fibre radius in voxels (both phantoms: 10 μm fibres)
    import contextlib
    import io

    # max_jump in voxels between detections in consecutive slices: the integer peak positions jitter by
    # ±1 voxel on top of the fibres' drift, so it must scale with the radius in voxels (0.6 r); the former
    # 0.4 r (2 voxels at 0.81 μm) broke ring-spun tracks into pieces (recall 0.705; see docs/track.md)
    with contextlib.redirect_stdout(io.StringIO()):
        tr = ftt.track_fibres(vol=v, std=0.5 * r_px, min_distance=max(1, int(round(r_px))), threshold_abs=0.5,
                              max_jump=max(2, int(round(0.6 * r_px))), max_skip=5, momentum=0.3,
                              track_min_length=int(min_length_um / ph.voxel_um), smoothtrack_gaussian=True,
                              sigma=3)
    out = []
    for t in tr:
        t = np.asarray(t, np.float64)
        if len(t) < 2:
            continue
        # fibretracker returns (x, y, z) = (column, row, slice) in voxels
        out.append(Fibre(len(out) + 1, t[:, :3] * ph.voxel_um))
    return out


def part_b(args):
    print(f"\nB. peers on the same phantoms (min_length_um {args.min_length:g})")
    sets = [("tiny", make_phantom("tiny", seed=1, n_slices=min(args.slices * 2, 240))),
            ("ring-spun", make_phantom("ring-spun", seed=1, n_slices=args.slices, width_px=args.width,
                                       height_px=args.width))]
    print(HDR)
    try:
        import fibretracker  # noqa: F401, PLC0415

        have_ft = True
    except ImportError:
        have_ft = False
    for tag, ph in sets:
        runs = [("ct2fibre.track", lambda: ours(ph, TrackParams(min_length_um=args.min_length))),
                ("NN baseline", lambda: timed(lambda: track_nearest_neighbour(
                    ph.volume, voxel_um=ph.voxel_um, min_length_um=args.min_length)))]
        if have_ft:
            runs.append(("fibretracker", lambda: timed(lambda: _fibretracker(ph, args.min_length))))
        best = {}
        for _ in range(args.repeat):  # interleaved, so drifting machine load hits all alike
            for name, fn in runs:
                tracks, wall, cpu = fn()
                w0, c0 = best.get(name, (np.inf, np.inf, None))[:2]
                best[name] = (min(w0, wall), min(c0, cpu), tracks)
        for name, _ in runs:
            wall, cpu, tracks = best[name]
            row(f"{tag}: {name}", ph, tracks, wall, cpu, args.min_length)
        if not have_ft:
            print(f"{tag}: fibretracker not installed (pip install fibretracker)")


def part_c(args):
    print("\nC. accuracy against noise (tiny phantom, seed 2; noise_sigma of the grey range, "
          "contrast 0.50; poisson_gain scaled alike)")
    print(HDR)
    for ns in (0.0, 0.025, 0.05, 0.1, 0.15):
        ph = make_phantom("tiny", seed=2, noise_sigma=ns, poisson_gain=0.16 * ns)
        snr = 0.5 / max(np.sqrt(ns**2 + 0.16 * ns * 0.62), 1e-9)
        tracks, wall, cpu = ours(ph, TrackParams(min_length_um=args.min_length))
        row(f"sigma {ns:.3f} (SNR {snr:5.1f})" if ns else "noise-free", ph, tracks, wall, cpu, args.min_length)


def part_d(args):
    print("\nD. accuracy against voxel size (tiny phantom geometry, fibre diameter 10 um)")
    print(HDR)
    for d_px in (4, 6, 8, 10, 12, 14):
        vs = 10.0 / d_px
        n = int(round(240 / vs))
        w = int(round(120 / vs))
        ph = make_phantom("tiny", seed=3, voxel_um=vs, n_slices=n, width_px=w, height_px=w, psf_sigma_px=0.7)
        tracks, wall, cpu = ours(ph, TrackParams(min_length_um=args.min_length))
        row(f"diameter {d_px:2d} px ({vs:.3f} um)", ph, tracks, wall, cpu, args.min_length)
        if d_px == 4:  # fibres in contact correlate ~70-78 at this sampling: a lower seed threshold
            tracks, wall, cpu = ours(ph, TrackParams(min_length_um=args.min_length, min_seed_correlation=70.0))
            row("  4 px, min_seed_corr. 70", ph, tracks, wall, cpu, args.min_length)


def part_e(args):
    print(f"\nE. run time and peak memory against volume size (ring-spun, centre crop {args.width}^2 px, "
          f"streamed in slabs of {args.slab} slices; peak = tracemalloc peak of the tracking call)")
    print(f"{'slices':>6} {'Y x X':>9} {'MVoxel':>7} {'wall s':>7} {'cpu s':>6} {'MVx/s wall':>10} "
          f"{'MVx/s cpu x2':>12} {'s/MVx':>6} {'peak MB':>8} {'fibres':>6}")
    for n in args.sizes:
        ph = make_phantom("ring-spun", seed=4, n_slices=n, width_px=args.width, height_px=args.width)
        tracemalloc.start()
        res, wall, cpu = timed(lambda: track_fibres(ph.volume, voxel_um=ph.voxel_um, slab=args.slab,
                                                    params=TrackParams(min_length_um=args.min_length)))
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        mv = ph.volume.size / 1e6
        print(f"{n:6d} {args.width:4d}x{args.width:<4d} {mv:7.2f} {wall:7.2f} {cpu:6.2f} {mv / wall:10.2f} "
              f"{2 * mv / cpu:12.2f} {wall / mv:6.3f} {peak:8.0f} {len(res.fibres):6d}", flush=True)


def part_f(args):
    print(f"\nF. free fibre ends (ring-spun crop {args.end_slices} slices x {args.width}^2 px, seed 5, staple "
          f"length 300 um (cv 0.3) instead of 38 mm; min_length_um 30; truth fibres >= 30 um; found = best "
          f"track ends within 2 diameters (20 um) of the truth end)")
    print(f"{'case':<28} {'ends':>5} {'found':>6} {'median um':>9} {'mean um':>8} {'merg':>4} "
          f"{'recall':>6} {'prec':>6} {'compl':>6} {'wall s':>7}")
    ph = make_phantom("ring-spun", seed=5, n_slices=args.end_slices, width_px=args.width, height_px=args.width,
                      staple_length_um=300.0, staple_length_cv=0.3)
    truth = [f for f in ph.fibres if f.curved_length_um >= 30.0]
    for name, kw in (("default", {}), ("max_gap_um 6 (old default)", {"max_gap_um": 6.0})):
        tracks, wall, _ = ours(ph, TrackParams(min_length_um=30.0, **kw))
        s = score_tracks(tracks, truth, bounds_um=_bounds(ph))
        print(f"{name:<28} {s.free_ends:5d} {s.free_ends_found:6.3f} {s.free_end_median_um:9.2f} "
              f"{s.free_end_error_um:8.2f} {s.merges:4d} {s.recall:6.3f} {s.precision:6.3f} "
              f"{s.completeness:6.3f} {wall:7.2f}", flush=True)


def part_g(args):
    print(f"\nG. fibres cut by the x-y faces (ring-spun crop {args.slices} slices x 200^2 px, seed 1: the faces "
          f"cut the yarn; cut = truth axis within one radius of a face; face recall over samples with the axis "
          f"inside and within one radius of the face; outside = truth length with the axis outside the faces, "
          f"out of scope; rec in = recall over the truth with the axis inside)")
    print(f"{'case':<28} {'truth':>5} {'cut':>4} {'face rec':>8} {'outside':>7} {'recall':>6} {'prec':>6} "
          f"{'rec in':>6} {'RMS vx':>6} {'wall s':>7} {'cpu s':>6}")
    ph = make_phantom("ring-spun", seed=1, n_slices=args.slices, width_px=200, height_px=200)
    tracks, wall, cpu = ours(ph, TrackParams(min_length_um=args.min_length))
    s = score_tracks(tracks, ph.fibres, bounds_um=_bounds(ph))
    print(f"{'ct2fibre.track':<28} {s.n_truth:5d} {s.n_face_cut:4d} {s.face_cut_recall:8.3f} {s.outside_share:7.3f} "
          f"{s.recall:6.3f} {s.precision:6.3f} {s.recall_inside:6.3f} {s.rms_um / ph.voxel_um:6.3f} {wall:7.2f} "
          f"{cpu:6.2f}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", default="ABCDEFG", help="which tables, e.g. AB (default all)")
    ap.add_argument("--quick", action="store_true", help="small crops (a few minutes on a loaded machine)")
    ap.add_argument("--slices", type=int, default=300)
    ap.add_argument("--width", type=int, default=300)
    ap.add_argument("--min-length", type=float, default=50.0)
    ap.add_argument("--sizes", type=int, nargs="+", default=[128, 256, 512, 1024])
    ap.add_argument("--slab", type=int, default=128, help="core slices per slab in part E")
    ap.add_argument("--repeat", type=int, default=1,
                    help="part B: run each tracker this many times, interleaved; report the minimum wall and CPU")
    ap.add_argument("--end-slices", type=int, default=240, help="slices of the staple-heavy crop in part F")
    ap.add_argument("--dense", action="store_true", help="include the slow dense-candidate case in A")
    args = ap.parse_args(argv)
    if args.quick:
        args.slices, args.sizes = 120, [128, 256, 384, 512]
    print(f"threads: numba {os.environ.get('NUMBA_NUM_THREADS', 'default')}, load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (wall times are inflated under load; "
          f"'cpu x2' = throughput if the CPU time were spread over 2 free cores)")
    warm_up()
    for part, fn in zip("ABCDEFG", (part_a, part_b, part_c, part_d, part_e, part_f, part_g)):
        if part in args.part.upper():
            fn(args)


if __name__ == "__main__":
    main()
