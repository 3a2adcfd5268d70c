"""Imaging benchmarks: throughput of each stage, stitching error vs run time, bounded-memory scale run.

Run from the repository root::

    nice python benchmarks/bench_imaging.py                 # all three parts
    nice python benchmarks/bench_imaging.py --part throughput --slices 48 --threads 2
    nice python benchmarks/bench_imaging.py --part full             # full preprocess, 1 vs 2 threads only
    nice python benchmarks/bench_imaging.py --part stitch
    nice python benchmarks/bench_imaging.py --part separation      # on ct2fibre.phantom tiny
    nice python benchmarks/bench_imaging.py --part centreline      # ring-spun crop + tiny, both truths
    nice python benchmarks/bench_imaging.py --part scale --cap-mb 200

Prints Markdown tables. The study-like stack: 10 um fibres at 0.81 um voxels
(radius ~6 px), ~270 fibres per slice in a ~230 um yarn, 360 x 360 px slices,
uint8 with noise; made by the small synthetic generator of the tests (discs on
helices, blurred) -- ``ct2fibre.phantom`` is used instead when it is installed
and ``--phantom`` is given.

Throughput is MVoxel/s of (Z * Y * X) input voxels, best of ``--repeat`` runs,
measured side by side in one process against ``numpy.copy`` of the same
array and the plain scipy / scikit-image equivalents.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.ct2fibre._imaging_synth import synth_segments, synth_yarn  # noqa: E402


def study_like(nz: int, seed: int = 0):
    r = 6.0
    n = 270
    return synth_yarn(nz, 360, 360, n_fibres=n, fibre_radius_px=r, yarn_radius_px=r * np.sqrt(n / 0.45),
                      packing_gap_px=0.5, axis_amplitude_px=4.0, twist_slices_per_turn=1500.0,
                      noise=18.0, seed=seed)


_CPU = {}


def best(fn, repeat):
    """Best wall time of ``repeat`` runs; the CPU time (all threads) of that run goes to _CPU['last']."""
    t = np.inf
    out = None
    for _ in range(repeat):
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        if dt < t:
            t = dt
            _CPU["last"] = time.process_time() - c0
    return t, out


def table(rows, head):
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---" for _ in head) + "|")
    for r in rows:
        print("| " + " | ".join(str(v) for v in r) + " |")
    print()


def _serial_vs_parallel(vol, th, repeat):
    """Full preprocess with 1 and ``th`` threads interleaved: {n: [best wall, its CPU, _]}, result, identical?"""
    from ct2fibre.preprocess import preprocess

    runs = {1: [np.inf, 0.0, None], th: [np.inf, 0.0, None]}
    for _ in range(repeat):
        for n in runs:
            t1, res_n = best(lambda: preprocess(vol, labels=True, threads=n), 1)
            if t1 < runs[n][0]:
                runs[n][:2] = t1, _CPU["last"]
            runs[n][2] = res_n
    res = runs[th][2]
    same = np.array_equal(runs[1][2].labels, res.labels) and np.array_equal(runs[1][2].mask, res.mask)
    return runs, res, same


def part_full(args):
    """Only the full preprocess, serial vs parallel interleaved (quick: run it when the machine is idle)."""
    y = study_like(args.slices)
    vol = y.volume
    n = vol.size / 1e6
    runs, _, same = _serial_vs_parallel(vol, args.threads, 3 * args.repeat)
    print(f"## Full preprocess (median 3, Otsu, watershed) of {vol.shape} {vol.dtype}, best of {3 * args.repeat}, "
          f"threads interleaved\n")
    table([[k, f"{v[0] * 1e3:.1f}", f"{v[1] * 1e3:.1f}", f"{v[1] / v[0]:.2f}", f"{n / v[0]:.1f}", f"{n / v[1]:.1f}"]
           for k, v in runs.items()], ["threads", "wall ms", "CPU ms", "cores used", "MVoxel/s (wall)", "MVoxel/CPU-s"])
    print(f"threads={args.threads} vs 1: {runs[1][0] / runs[args.threads][0]:.2f}x wall; labels and mask "
          f"voxel-identical: {same}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs\n")


def part_throughput(args):
    import cv2
    import scipy.ndimage as ndi
    from skimage.filters import threshold_otsu
    from skimage.morphology import h_maxima
    from skimage.segmentation import watershed as sk_watershed

    from ct2fibre.centreline import slice_statistics, yarn_centreline
    from ct2fibre.preprocess import (
        compute_threshold,
        median,
        preprocess,
        separate_fibres,
        separation_score,
    )
    from ct2fibre.preprocess._threshold import apply_threshold

    t0 = time.perf_counter()
    y = study_like(args.slices)
    vol = y.volume
    nvox = vol.size / 1e6
    th = args.threads
    print(f"## Throughput: {vol.shape} {vol.dtype} ({vol.nbytes / 1e6:.1f} MB), {th} threads, "
          f"best of {args.repeat} (stack made in {time.perf_counter() - t0:.1f} s)\n")
    rows = []

    def add(stage, impl, t, ref=None, n=None):
        n = nvox if n is None else n
        cpu = _CPU["last"]
        rate = n / t
        rows.append([stage, impl, f"{t * 1e3:.1f}", f"{cpu * 1e3:.1f}", f"{rate:.1f}", f"{n / cpu:.1f}",
                     "" if ref is None else f"{rate / ref[0]:.2f}", "" if ref is None else f"{n / cpu / ref[1]:.2f}"])
        return rate, n / cpu

    t_copy, _ = best(lambda: np.copy(vol), 10 * args.repeat)
    copy_rate = add("copy", "numpy.copy", t_copy)
    t, filt = best(lambda: median(vol, 3, threads=th), args.repeat)
    add("median 3x3 per slice", "ct2fibre (OpenCV, threads)", t, copy_rate)
    sub = vol[: max(2, args.slices // 8)]
    t, _ = best(lambda: ndi.median_filter(sub, size=(1, 3, 3), mode="nearest"), 1)
    add("median 3x3 per slice", f"scipy.ndimage.median_filter ({len(sub)} slices)", t, copy_rate, sub.size / 1e6)
    t, _ = best(lambda: median(sub, 3, mode="3d", threads=th), 1)
    add("median 3x3x3", f"ct2fibre (scipy.ndimage, {len(sub)} slices)", t, copy_rate, sub.size / 1e6)
    t, thr = best(lambda: compute_threshold(vol, median_size=3, sample=64, threads=th), args.repeat)
    add("Otsu (global, incl. median of sample)", "ct2fibre", t, copy_rate)
    t, _ = best(lambda: threshold_otsu(filt), args.repeat)
    add("Otsu (global) of filtered stack", "skimage.threshold_otsu", t, copy_rate)
    t, _ = best(lambda: apply_threshold(filt, thr), args.repeat)
    add("apply threshold", "ct2fibre", t, copy_rate)
    t, mask = best(lambda: preprocess(vol, watershed=False, threads=th).mask, args.repeat)
    add("median + threshold (Otsu of a 64-slice sample)", "ct2fibre preprocess(watershed=False)", t, copy_rate)
    t, _ = best(lambda: preprocess(vol, watershed=False, threshold=thr, threads=th).mask, args.repeat)
    mt_rate = add("median + threshold (given threshold)",
                  f"ct2fibre preprocess(watershed=False, threshold=T, threads={th}): fused kernel", t, copy_rate)
    t, _ = best(lambda: preprocess(vol, watershed=False, threshold=thr, threads=1).mask, args.repeat)
    mt1_rate = add("median + threshold (given threshold)",
                   "ct2fibre preprocess(watershed=False, threshold=T, threads=1): fused kernel", t, copy_rate)
    t, _ = best(lambda: apply_threshold(median(vol, 3, threads=th), thr), args.repeat)
    add("median + threshold (given threshold)", "ct2fibre median (OpenCV) then apply_threshold (cv2)", t, copy_rate)
    t, labels = best(lambda: separate_fibres(mask, threads=th), args.repeat)
    add("watershed per slice", "ct2fibre (numba h-maxima flood)", t, copy_rate)

    def sk_ws(m):
        out = np.zeros(m.shape, np.int32)
        for k in range(len(m)):
            d = ndi.distance_transform_edt(m[k])
            markers, _ = ndi.label(h_maxima(d, 0.5))
            out[k] = sk_watershed(-d, markers, mask=m[k], watershed_line=True)
        return out

    nsub = max(2, args.slices // 8)
    t, sk_lab = best(lambda: sk_ws(mask[:nsub]), 1)
    add("watershed per slice", f"scipy EDT + skimage h_maxima + watershed ({nsub} slices)", t, copy_rate,
        mask[:nsub].size / 1e6)
    runs, res, same = _serial_vs_parallel(vol, th, 3 * args.repeat)
    _CPU["last"] = runs[1][1]
    add("full preprocess (median, Otsu, watershed)", "ct2fibre preprocess, threads=1", runs[1][0], copy_rate)
    _CPU["last"] = runs[th][1]
    full_rate = add("full preprocess (median, Otsu, watershed)", f"ct2fibre preprocess, threads={th}", runs[th][0],
                    copy_rate)
    t, _ = best(lambda: slice_statistics(res.mask, threads=th), args.repeat)
    add("centreline of mask", "ct2fibre slice_statistics (trimmed, R95)", t, copy_rate)
    t, _ = best(lambda: [ndi.center_of_mass(m) for m in res.mask], args.repeat)
    add("centroid of mask", "scipy.ndimage.center_of_mass per slice", t, copy_rate)
    t, _ = best(lambda: yarn_centreline(vol, voxel_um=0.81, threads=th), args.repeat)
    add("centreline of grey (median+Otsu+centre)", "ct2fibre yarn_centreline", t, copy_rate)
    table(rows, ["stage", "implementation", "wall ms", "CPU ms", "MVoxel/s (wall)", "MVoxel/CPU-s",
                 "x copy (wall)", "x copy (CPU)"])
    print(f"median+threshold / copy = {mt_rate[0] / copy_rate[0]:.2f} wall with {th} threads, "
          f"{mt1_rate[0] / copy_rate[0]:.2f} with 1 thread (target >= 0.25); full preprocess {full_rate[0]:.1f} MVoxel/s wall, {full_rate[1]:.1f} MVoxel/CPU-s on {th} threads (target >= 50). "
          f"Load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs "
          "(MVoxel/CPU-s x cores is the rate on idle cores)")
    print(f"full preprocess threads={th} vs threads=1: {runs[1][0] / runs[th][0]:.2f}x wall, "
          f"labels and mask voxel-identical: {same}\n")

    # median backends per dtype and size (what _median._cv2_ok picks)
    import cv2 as _cv2

    from ct2fibre.preprocess._median import _cv2_ok

    few = vol[:8]
    mrows = []
    for dt in (np.uint8, np.uint16, np.float32):
        a = few.astype(dt) * (200 if dt == np.uint16 else 1)
        for k in (3, 5, 7):
            tc = np.inf
            if dt == np.uint8 or k <= 5:
                tc, oc = best(lambda: [_cv2.medianBlur(a[i], k) for i in range(len(a))], args.repeat)
            ts, os_ = best(lambda: ndi.median_filter(a, size=(1, k, k), mode="nearest"), 1)
            same = "yes" if np.isfinite(tc) and np.array_equal(np.stack(oc), os_) else ("n/a" if not np.isfinite(tc) else "NO")
            mrows.append([np.dtype(dt).name, k, f"{a.size / 1e6 / tc:.0f}" if np.isfinite(tc) else "not supported",
                          f"{a.size / 1e6 / ts:.1f}", f"{ts / tc:.0f}" if np.isfinite(tc) else "", same,
                          "OpenCV" if _cv2_ok(np.dtype(dt), k) else "scipy"])
    print("## Median per slice: OpenCV medianBlur vs scipy.ndimage.median_filter (8 slices, 1 thread, MVoxel/s wall)\n")
    table(mrows, ["dtype", "size", "OpenCV", "scipy", "speed-up", "identical", "ct2fibre uses"])

    s_ours = separation_score(res.labels, y.centres, y.fibre_radius_px)
    raw = np.stack([cv2.connectedComponents(m.view(np.uint8), connectivity=8)[1] for m in mask[:nsub]])
    s_raw = separation_score(raw, y.centres[:nsub], y.fibre_radius_px)
    s_sk = separation_score(sk_lab, y.centres[:nsub], y.fibre_radius_px)
    s_nomed = separation_score(preprocess(vol[:nsub], median_size=1, labels=True, threads=th).labels,
                               y.centres[:nsub], y.fibre_radius_px)
    rows = [["no watershed (connected components)", s_raw],
            ["ct2fibre watershed (median 3, h 0.5 px)", s_ours],
            ["ct2fibre watershed (no median)", s_nomed],
            ["skimage watershed (h_maxima 0.5)", s_sk]]
    print(f"## Separation quality (share of truth fibre cross-sections that are exactly one label; "
          f"{y.centres.shape[1]} fibres/slice, radius {y.fibre_radius_px} px, gap 0.5 px)\n")
    table([[name, s["n"], f"{s['one_label']:.3f}", f"{s['merged']:.3f}", f"{s['split']:.3f}", f"{s['missed']:.3f}"]
           for name, s in rows], ["method", "sections", "one label", "merged", "split", "missed"])


def part_phantom_separation(args):
    """Separation quality on ct2fibre.phantom's tiny preset (truth fibre sections)."""
    import cv2

    from ct2fibre.phantom import make_phantom
    from ct2fibre.preprocess import preprocess, separation_score

    ph = make_phantom("tiny", seed=0)
    c, r = ph.truth_sections_px()
    rows = []
    mask = preprocess(ph.volume, watershed=False).mask
    raw = np.stack([cv2.connectedComponents(s.view(np.uint8), connectivity=8)[1] for s in mask])
    rows.append(["no watershed (connected components)", separation_score(raw, c, r)])
    for name, kw in [("median 3 per slice, h 0.5 px (default, the study's chain)", {}),
                     ("median 3x3x3, h 0.5 px", {"median_mode": "3d"}),
                     ("median 3 per slice, h 0.25 px", {"h_px": 0.25}),
                     ("no median, h 0.5 px", {"median_size": 1})]:
        rows.append([name, separation_score(preprocess(ph.volume, labels=True, **kw).labels, c, r)])
    print(f"## Separation quality on the tiny phantom ({ph.shape}, {len(ph.fibres)} fibres, min gap "
          f"{ph.params.min_gap_um} um = {ph.params.min_gap_um / ph.voxel_um:.1f} px)\n")
    table([[n, s["n"], f"{s['one_label']:.3f}", f"{s['merged']:.3f}", f"{s['split']:.3f}", f"{s['missed']:.3f}"]
           for n, s in rows], ["preprocess", "sections", "one label", "merged", "split", "missed"])


def part_centreline(args):
    """Centre error of yarn_centreline against both truths of ct2fibre.phantom (yarn_true.csv columns)."""
    from ct2fibre.centreline import yarn_centreline
    from ct2fibre.phantom import make_phantom

    rows = []
    for preset, nz in (("ring-spun", args.centreline_slices), ("tiny", None)):
        t0 = time.perf_counter()
        ph = make_phantom(preset, seed=0, **({} if nz is None else {"n_slices": nz}))
        t_make = time.perf_counter() - t0
        vs, t = ph.voxel_um, ph.yarn
        a = t.attrs
        cx, cy = a["fibre_area_centroid_x_um"], a["fibre_area_centroid_y_um"]

        def rms(x, y, tx, ty):
            return float(np.sqrt(np.nanmean((x - tx) ** 2 + (y - ty) ** 2)) / vs)

        name = f"{preset} {ph.shape[0]} x {ph.shape[1]} x {ph.shape[2]}, {int(np.median(a['n_fibres']))} fibres/slice"
        rows.append([name, "truth fibre-area centroid itself", "", f"{rms(cx, cy, t.x_um, t.y_um):.2f}",
                     f"{rms(a['fibre_centroid_x_um'], a['fibre_centroid_y_um'], t.x_um, t.y_um):.2f}", f"(made in {t_make:.1f} s)"])
        for trim, smooth in ((1.5, None), (0.0, None), (1.5, 25.0)):
            t0 = time.perf_counter()
            y = yarn_centreline(ph.volume, voxel_um=vs, trim=trim, smooth_um=smooth, threads=args.threads)
            dt = time.perf_counter() - t0
            rows.append([name, f"yarn_centreline trim {trim}, smooth {smooth or 'off'}" + (" um" if smooth else ""),
                         f"{rms(y.x_um, y.y_um, cx, cy):.2f}", f"{rms(y.x_um, y.y_um, t.x_um, t.y_um):.2f}",
                         f"{rms(y.x_um, y.y_um, a['fibre_centroid_x_um'], a['fibre_centroid_y_um']):.2f}", f"{dt:.2f}"])
    print("## Centreline: RMS centre error (voxels) against the two truths of yarn_true.csv\n")
    print("Target < 1 voxel against the fibre-area centroid (fibre_area_centroid_*: what a centre of mass "
          "measures); the design axis (x_um, y_um = design_axis_*) is the packing disc's centre.\n")
    table(rows, ["phantom", "estimate", "vs fibre-area centroid", "vs design axis", "vs mean of fibre centres",
                 "time s"])


def part_stitch(args):
    from ct2fibre.stitch import stitch

    yarn = dict(ny=96, nx=96, n_fibres=36, fibre_radius_px=4.0, yarn_radius_px=4.0 * np.sqrt(36 / 0.45))
    rng = np.random.default_rng(7)
    cases = []
    for straight in (False, True):
        for ov in (10, 30, 100):
            for frac in (False, True):
                d = rng.uniform(-5, 5, 2)
                cases.append((straight, ov, tuple(np.round(d, 2) if frac else np.round(d)), float(rng.choice([0.8, 1.2]))))
    rows = []
    tot = {"sd": [0, 0, 0.0, 0.0], "image": [0, 0, 0.0, 0.0]}
    for straight, ov, d, g in cases:
        segs, truth = synth_segments([ov + 40, ov + 40], [ov], [(0.0, 0.0), d], gains=[1.0, g], seed=ov + 3 * straight,
                                     axis_amplitude_px=0.0 if straight else 3.0, **yarn)
        tr = truth[0]
        for m in ("sd", "image"):
            t0 = time.perf_counter()
            try:
                j = stitch(segs, voxel_um=1.0, method=m, max_overlap=ov + 40).junctions[0]
                dt = time.perf_counter() - t0
                dn = j.overlap_slices - tr["overlap_slices"]
                e = float(np.hypot(j.shift_px[0] - tr["shift_px"][0], j.shift_px[1] - tr["shift_px"][1]))
                conf = f"{j.confidence:.2f}"
            except Exception as exc:  # noqa: BLE001 - a benchmark reports failures
                dt = time.perf_counter() - t0
                dn, e, conf = "error", float("nan"), type(exc).__name__
            tt = tot[m]
            tt[0] += 1
            tt[1] += dn == 0
            if dn == 0:
                tt[2] = max(tt[2], e)
            tt[3] += dt
            rows.append(["straight" if straight else "sinuous", ov, f"({d[0]:g}, {d[1]:g})", g, m, dn,
                         f"{e:.3f}", conf, f"{dt:.2f}"])
    try:
        from ct2fibre.phantom import make_phantom, make_segments
    except ImportError:
        make_phantom = None
    if make_phantom is not None:
        ph = make_phantom("tiny", seed=0)
        for k, mn, mx, sub, seed in [(3, 10, 12, True, 1), (2, 100, 100, True, 2), (3, 30, 60, False, 3), (3, 10, 60, True, 4)]:
            segs, rep = make_segments(ph, k, seed=seed, min_overlap=mn, max_overlap=mx, subpixel=sub, brightness=0.2)
            gains = [s["gain"] for s in rep["segments"]]
            for m in ("sd", "image"):
                t0 = time.perf_counter()
                res = stitch(segs, voxel_um=ph.voxel_um, method=m, max_overlap=120)
                dt = (time.perf_counter() - t0) / len(res.junctions)
                for i, (j, tr) in enumerate(zip(res.junctions, rep["junctions"])):
                    dn = j.overlap_slices - tr["overlap_slices"]
                    e = float(np.hypot(j.shift_px[0] - tr["shift_px"][0], j.shift_px[1] - tr["shift_px"][1]))
                    tt = tot[m]
                    tt[0] += 1
                    tt[1] += dn == 0
                    if dn == 0:
                        tt[2] = max(tt[2], e)
                    tt[3] += dt
                    d = tr["shift_px"]
                    rows.append([f"phantom tiny, junction {i + 1}/{k}", tr["overlap_slices"], f"({d[0]:.2f}, {d[1]:.2f})",
                                 f"{gains[i + 1] / gains[i]:.2f}", m, dn, f"{e:.3f}", f"{j.confidence:.2f}", f"{dt:.2f}"])
    # study-like slices (360 x 360 px, 270 fibres of radius 6 px): cost at a realistic size
    r = 6.0
    big = dict(ny=360, nx=360, n_fibres=270, fibre_radius_px=r, yarn_radius_px=r * np.sqrt(270 / 0.45),
               packing_gap_px=0.5, twist_slices_per_turn=1500.0)
    for ov, d in ((40, (1.62, -2.37)),):
        segs, truth = synth_segments([ov + 60, ov + 60], [ov], [(0.0, 0.0), d], gains=[1.0, 0.85], seed=5, **big)
        tr = truth[0]
        for m in ("sd", "image"):
            t0 = time.perf_counter()
            j = stitch(segs, voxel_um=1.0, method=m, max_overlap=ov + 60).junctions[0]
            dt = time.perf_counter() - t0
            dn = j.overlap_slices - tr["overlap_slices"]
            e = float(np.hypot(j.shift_px[0] - tr["shift_px"][0], j.shift_px[1] - tr["shift_px"][1]))
            rows.append(["study-like 360 x 360 px", ov, f"({d[0]:g}, {d[1]:g})", 0.85, m, dn, f"{e:.3f}",
                         f"{j.confidence:.2f}", f"{dt:.2f}"])
    print("## Stitching: error vs run time per junction (synthetic: 96 x 96 px slices, 2 segments of overlap + 40 "
          "slices; phantom: tiny preset 120 x 120 px, make_segments with brightness 0.2)\n")
    table(rows, ["centreline", "true overlap", "drift px", "gain", "method", "overlap error (slices)",
                 "shift error px", "confidence", "time s"])
    table([[m, f"{v[1]}/{v[0]}", f"{v[2]:.3f}", f"{v[3] / v[0]:.2f}"]
           for m, v in tot.items()], ["method", "overlap exact", "max shift error px (exact cases)", "mean time s"])


def _peak_rss_mb() -> float:
    """VmHWM of this process (MB); ru_maxrss would carry the parent's peak across fork + exec."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _scale_child(src, cap_mb):
    """Run in a fresh process: preprocess + centreline of a file, peak RSS."""
    from ct2fibre.centreline import centreline_to_csv
    from ct2fibre.preprocess import preprocess_to_tiff

    tmp = Path(src).parent
    # warm up (numba compiles, imports) on a tiny stack so the baseline holds them
    from tests.ct2fibre._imaging_synth import synth_yarn as _sy

    _v = _sy(4, 48, 48, n_fibres=8, fibre_radius_px=4.0, yarn_radius_px=20.0).volume
    from ct2fibre.centreline import yarn_centreline
    from ct2fibre.preprocess import preprocess

    yarn_centreline(preprocess(_v).mask, voxel_um=1.0)
    base = _peak_rss_mb()
    t0 = time.perf_counter()
    thr = preprocess_to_tiff(src, tmp / "mask.tif", slab=32, threads=2)
    t1 = time.perf_counter()
    y = centreline_to_csv(tmp / "mask.tif", tmp / "yarn.csv", slab=64)
    t2 = time.perf_counter()
    rss = _peak_rss_mb()
    print(json.dumps({"threshold": thr, "preprocess_s": t1 - t0, "centreline_s": t2 - t1,
                      "peak_rss_mb": rss, "baseline_rss_mb": base, "valid": int(y.valid.sum()), "slices": len(y)}))


def part_scale(args):
    from ct2fibre.io import write_volume

    cap = args.cap_mb
    block = study_like(32, seed=1).volume
    ny, nx = block.shape[1:]
    rows = []
    for factor in (1.5, 3.0):
        nz = int(np.ceil(cap * factor * 1e6 / (ny * nx) / 32) * 32)
        with tempfile.TemporaryDirectory() as d:
            src = Path(d) / "big.tif"

            def slabs():
                for k in range(nz // 32):  # the block, reversed every other time: continuous along z
                    yield block if k % 2 == 0 else block[::-1]

            write_volume(src, slabs(), voxel_um=0.81, shape=(nz, ny, nx), dtype=np.uint8)
            size_mb = src.stat().st_size / 1e6
            out = subprocess.run([sys.executable, __file__, "--scale-child", str(src), "--cap-mb", str(cap)],
                                 capture_output=True, text=True, cwd=ROOT, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append([f"{nz} x {ny} x {nx} uint8", f"{size_mb:.0f}", cap, f"{r['baseline_rss_mb']:.0f}",
                     f"{r['peak_rss_mb']:.0f}", f"{r['peak_rss_mb'] - r['baseline_rss_mb']:.0f}",
                     f"{r['preprocess_s']:.1f}", f"{nz * ny * nx / 1e6 / r['preprocess_s']:.1f}",
                     f"{r['centreline_s']:.1f}", f"{r['valid']}/{r['slices']}"])
    print("## Scale: preprocess (slab 32) + centreline streamed file to file, in a fresh process\n")
    table(rows, ["stack", "file MB", "cap MB", "RSS after imports+JIT MB", "peak RSS MB", "peak - baseline MB",
                 "preprocess s", "MVoxel/s (wall)", "centreline s", "valid slices"])


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--part", choices=("throughput", "full", "separation", "centreline", "stitch", "scale", "all"),
                   default="all")
    p.add_argument("--centreline-slices", type=int, default=120, help="slices of the ring-spun crop")
    p.add_argument("--slices", type=int, default=160)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--cap-mb", type=int, default=200, help="memory cap for the scale run (stack is 1.5 x larger)")
    p.add_argument("--scale-child", metavar="SRC", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.scale_child:
        _scale_child(a.scale_child, a.cap_mb)
        return
    import logging

    logging.basicConfig(level=logging.ERROR)
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs visible\n")
    if a.part in ("throughput", "all"):
        part_throughput(a)
    if a.part == "full":
        part_full(a)
    if a.part in ("separation", "all"):
        part_phantom_separation(a)
    if a.part in ("centreline", "all"):
        part_centreline(a)
    if a.part in ("stitch", "all"):
        part_stitch(a)
    if a.part in ("scale", "all"):
        part_scale(a)


if __name__ == "__main__":
    main()
