"""``ct2fibre demo``: the whole chain on the bundled sample, scored against its ground truth.

Every stage runs through its own CLI subcommand (the file contracts of ``docs/contracts.md``),
so the demo proves that the published commands connect: scan segments → ``stitch`` →
``preprocess`` → ``centreline`` → ``track`` → ``migration`` → ``model`` → ``solver run``
(yarn tension, rotation restricted and free) → reports. Each hand-off is checked against the
sample's truth (stitch junctions, yarn axis, fibre centrelines) and the numbers are written to
``OUT/demo_summary.json`` and ``OUT/demo_report.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import math
import time
from pathlib import Path

import numpy as np

HELP = "run the whole chain on the bundled sample and score it against the truth"
DESCRIPTION = (
    "Stitch the sample's scan segments, preprocess, yarn centreline, track fibres, migration, build the "
    "beam model and stretch it in yarn tension with end rotation restricted and free; compare each "
    "stage with the sample's ground truth and write OUT/demo_report.md and OUT/demo_summary.json."
)

logger = logging.getLogger(__name__)

#: Yarn strain of the demo's tension runs (the study's strain; ``--strain`` sets it).
DEMO_STRAIN = 0.3
#: Mass scaling of the demo's tension runs. The study's 1e9 suits its 15 mm yarn; on the 0.24 mm
#: sample it would make the run dynamic (kinetic/internal energy > 1), so the demo scales less:
#: the loading time must be many times the scaled wave transit time along the sample.
DEMO_MASS_SCALING = 1e6
#: Minimum line length of the tracker in the demo. The study's 250 μm exceeds the 240-slice
#: sample (1 μm voxels), so every through-going fibre would be dropped.
DEMO_MIN_LENGTH_UM = 30.0
#: Gaussian smoothing of the yarn centre and radius along z (σ, μm). Per-slice centroid jitter
#: otherwise enters dY/dz and inflates Hearle's migration intensity several times over; 25 μm is
#: far below the sample's twist length (333 μm), so the yarn path itself is kept.
DEMO_YARN_SMOOTH_UM = 25.0


def sample_dir() -> Path:
    """The bundled sample folder (``sample_data/`` beside the package in a source checkout)."""
    return Path(__file__).resolve().parents[2] / "sample_data"


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="ct2fibre-demo", metavar="DIR", help="output folder (ct2fibre-demo)")
    p.add_argument("--sample", metavar="DIR",
                   help="sample folder with segment_*.tif, fibres_true.csv, yarn_true.csv, stitch_true.json "
                        "(default: the bundled sample_data/; regenerated with `ct2fibre phantom --preset tiny "
                        "--segments 3` when it is missing)")
    p.add_argument("--strain", type=float, default=DEMO_STRAIN, help=f"yarn strain of the tension runs ({DEMO_STRAIN})")
    p.add_argument("--friction", type=float, default=0.3, help="fibre-fibre friction coefficient (0.3)")
    p.add_argument("--mass-scaling", type=float, default=DEMO_MASS_SCALING,
                   help=f"mass scaling of the tension runs ({DEMO_MASS_SCALING:g}; the study's 1e9 is for 15 mm yarns)")
    p.add_argument("--min-length-um", type=float, default=DEMO_MIN_LENGTH_UM,
                   help=f"tracker minimum line length ({DEMO_MIN_LENGTH_UM:g} μm; the study's 250 μm exceeds the sample)")
    p.add_argument("--no-solve", action="store_true", help="stop after the model is built")
    p.add_argument("--quick", action="store_true",
                   help="short stretch (2 %% strain) for smoke tests; the chain is otherwise the same")


class _Chain:
    """Runs the stages one after the other and keeps the summary."""

    def __init__(self, out: Path):
        self.out = out
        self.summary: dict = {"stages": {}}

    def cli(self, prog: str, argv: list[str]) -> None:
        """Run one subcommand in-process; a non-zero exit stops the demo with its message."""
        if prog == "ct2fibre":
            from . import main
        else:
            from solver._cli import main
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            rc = main(argv)
        if rc != 0:
            from .._shared.errors import InputError

            msg = err.getvalue().strip().splitlines()
            raise InputError(f"demo stage `{prog} {' '.join(argv)}` failed (exit {rc}): "
                             f"{msg[-1] if msg else 'no message'}")

    def stage(self, name: str, fn) -> dict:
        print(f"[demo] {name} ...", flush=True)
        t0 = time.perf_counter()
        info = fn() or {}
        info["run_time_s"] = round(time.perf_counter() - t0, 3)
        self.summary["stages"][name] = info
        shown = ", ".join(f"{k}={_fmt(v)}" for k, v in info.items() if not isinstance(v, (dict, list)))
        print(f"[demo] {name}: {shown}", flush=True)
        return info


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _ensure_sample(sample: Path | None, out: Path, chain: _Chain) -> Path:
    src = sample if sample is not None else sample_dir()
    if sample is not None and not src.is_dir():
        from .._shared.errors import InputError

        raise InputError(f"{src}: sample folder not found")
    if not (src / "fibres_true.csv").is_file():
        src = out / "sample"
        print(f"[demo] no bundled sample found; generating it in {src}", flush=True)
        chain.cli("ct2fibre", ["phantom", str(src), "--preset", "tiny", "--seed", "0", "--segments", "3"])
    return src


def _score_stitch(report: Path, truth: Path) -> dict:
    got = json.loads(report.read_text())["junctions"]
    ref = json.loads(truth.read_text())["junctions"]
    if len(got) != len(ref):
        return {"junctions": len(got), "junctions_true": len(ref)}
    ov_ok = all(int(g["overlap_slices"]) == int(r["overlap_slices"]) for g, r in zip(got, ref))
    err = [float(np.hypot(*(np.subtract(g["shift_px"], r["shift_px"])))) for g, r in zip(got, ref)]
    return {"junctions": len(got), "overlaps_exact": ov_ok, "max_shift_error_px": max(err, default=0.0)}


def _score_yarn(yarn_csv: Path, truth_csv: Path, voxel_um: float) -> dict:
    from ..io import read_yarn_csv

    got, ref = read_yarn_csv(yarn_csv), read_yarn_csv(truth_csv)
    z = np.intersect1d(np.round(got.z_um, 3), np.round(ref.z_um, 3))
    if z.size == 0:
        return {"slices_compared": 0}
    gi = np.searchsorted(np.round(got.z_um, 3), z)
    ri = np.searchsorted(np.round(ref.z_um, 3), z)
    ok = np.isfinite(got.x_um[gi]) & np.isfinite(got.y_um[gi])
    if got.valid is not None:
        ok &= np.asarray(got.valid, bool)[gi]
    d = np.hypot(got.x_um[gi] - ref.x_um[ri], got.y_um[gi] - ref.y_um[ri])[ok]
    info = {"slices_compared": int(ok.sum()),
            "centre_rms_error_voxel": float(np.sqrt(np.mean(d ** 2)) / voxel_um) if d.size else math.nan}
    cx, cy = ref.attrs.get("fibre_centroid_x_um"), ref.attrs.get("fibre_centroid_y_um")
    if cx is not None and cy is not None and d.size:
        # The centre of mass of a finite number of fibres is not the design axis: compare with both.
        dc = np.hypot(got.x_um[gi] - np.asarray(cx)[ri], got.y_um[gi] - np.asarray(cy)[ri])[ok]
        info["centroid_rms_error_voxel"] = float(np.sqrt(np.mean(dc ** 2)) / voxel_um)
    ax, ay = ref.attrs.get("fibre_area_centroid_x_um"), ref.attrs.get("fibre_area_centroid_y_um")
    if ax is not None and ay is not None and d.size:
        # ... and with the centre of the fibre area (sections weighted by area), which is what a
        # centre of mass of the mask measures: the truth the centreline target refers to
        da = np.hypot(got.x_um[gi] - np.asarray(ax)[ri], got.y_um[gi] - np.asarray(ay)[ri])[ok]
        info["area_centroid_rms_error_voxel"] = float(np.sqrt(np.mean(da ** 2)) / voxel_um)
    return info


def _score_tracks(fibres_csv: Path, truth_csv: Path) -> dict:
    from ..io import read_fibres_csv
    from ..track.score import score_tracks

    tracks, truth = read_fibres_csv(fibres_csv), read_fibres_csv(truth_csv)
    s = score_tracks(tracks, truth, spacing_um=1.0).as_dict()
    s = {k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in s.items()
         if isinstance(v, (int, float, np.integer, np.floating))}
    return {"fibres_tracked": len(tracks), "fibres_true": len(truth), **s}


def _voxel_um(volume: Path) -> float:
    from ..io import open_volume

    return float(open_volume(volume).voxel_um)


def _scene_toml(model_npz: Path, rotation: str, strain: float, friction: float, mass_scaling: float,
                voxel_um: float = 1.0) -> str:
    return f"""# Written by `ct2fibre demo`: yarn tension of the tracked sample's beam model (seed 000 set-up).
name = "demo-yarn-tension-{rotation}"

[geometry]
model = "{model_npz.resolve().as_posix()}"

[material]

[contact]
friction = {friction}

[load]
kind = "yarn-tension"
end_rotation = "{rotation}"
strain = {strain}
rate_mm_per_min = 100
mass_scaling = {mass_scaling:g}

[output]
history = ["force", "energy"]
fibres = ["max_principal_stress", "friction", "normal_force", "migration"]
frames = 4
# dynamic migration measured like the migration stage: slices every voxel, the centreline's
# smoothing
migration_step_um = {voxel_um:g}
migration_pixel_um = {voxel_um:g}
migration_smooth_um = {DEMO_YARN_SMOOTH_UM:g}
"""


def _history(results: Path) -> dict:
    import csv

    with open(results / "history.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    strain = np.array([float(r["strain"]) for r in rows])
    force = np.array([float(r["force_N"]) for r in rows])
    info = {"records": len(rows), "final_strain": float(strain[-1]) if rows else math.nan,
            "final_force_N": float(force[-1]) if rows else math.nan}
    k = max(len(rows) // 2, 1)
    info["force_rises_with_strain"] = bool(rows) and bool(force[-1] > force[k - 1] > force[0] - 1e-15)
    run_json = results / "run.json"
    if run_json.is_file():
        run = json.loads(run_json.read_text())
        info["status"] = run.get("status")
        summ = run.get("summary", {})
        for key in ("peak_force_N", "initial_slope_N", "max_kinetic_internal_ratio", "max_energy_balance_error",
                    "final_fibres_above_strength_pct", "final_mean_max_principal_stress_MPa",
                    "initial_mean_migration_factor_per_mm", "final_mean_migration_factor_per_mm", "n_steps",
                    "wall_time_s"):
            if key in summ:
                info[key] = summ[key]
    return info


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    chain = _Chain(out)
    t_all = time.perf_counter()
    sample = _ensure_sample(Path(args.sample) if args.sample else None, out, chain)
    chain.summary["sample"] = str(sample)
    chain.summary["settings"] = {
        "tracker_min_length_um": args.min_length_um, "yarn_smoothing_um": DEMO_YARN_SMOOTH_UM,
        "mass_scaling": args.mass_scaling, "friction": args.friction,
        "strain": 0.02 if args.quick else args.strain, "solve": not args.no_solve}
    segs = sorted(sample.glob("segment_*.tif"))
    stitched = out / "stitched.tif"

    if len(segs) >= 2:
        def do_stitch():
            chain.cli("ct2fibre", ["stitch", *map(str, segs), "--out", str(stitched),
                                   "--report", str(out / "stitch.json")])
            info = {"segments": len(segs)}
            if (sample / "stitch_true.json").is_file():
                info.update(_score_stitch(out / "stitch.json", sample / "stitch_true.json"))
            return info

        chain.stage("stitch", do_stitch)
    else:
        stitched = sample / "volume.tif"
        print("[demo] stitch: one volume, nothing to stitch", flush=True)
    voxel = _voxel_um(stitched)
    chain.summary["voxel_um"] = voxel

    def do_preprocess():
        from ..io import iter_slabs, open_volume

        chain.cli("ct2fibre", ["preprocess", str(stitched), "--out", str(out / "mask.tif")])
        fg = n = 0
        for slab in iter_slabs(open_volume(out / "mask.tif")):
            fg += int(np.count_nonzero(slab.data))
            n += slab.data.size
        return {"fibre_area_fraction": fg / max(n, 1)}

    chain.stage("preprocess", do_preprocess)

    def do_centreline():
        chain.cli("ct2fibre", ["centreline", str(out / "mask.tif"), "--out", str(out / "yarn.csv"),
                               "--smooth-um", f"{DEMO_YARN_SMOOTH_UM:g}"])
        if (sample / "yarn_true.csv").is_file():
            return _score_yarn(out / "yarn.csv", sample / "yarn_true.csv", voxel)
        return {}

    chain.stage("centreline", do_centreline)

    def do_track():
        chain.cli("ct2fibre", ["track", str(stitched), "--out", str(out / "fibres.csv"),
                               "--min-length-um", f"{args.min_length_um:g}"])
        return _score_tracks(out / "fibres.csv", sample / "fibres_true.csv")

    chain.stage("track", do_track)

    def _k_stats(csv_path: Path) -> tuple[int, float, float]:
        import csv

        with open(csv_path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        k = np.array([float(r["migration_factor_per_mm"]) for r in rows if r["migration_factor_per_mm"]])
        k = k[np.isfinite(k)]
        return len(rows), (float(k.mean()) if k.size else math.nan), (float(np.median(k)) if k.size else math.nan)

    def do_migration():
        chain.cli("ct2fibre", ["migration", str(out / "fibres.csv"), "--yarn", str(out / "yarn.csv"),
                               "--out", str(out / "migration.csv")])
        n, mean, median = _k_stats(out / "migration.csv")
        info = {"fibres": n, "mean_migration_factor_per_mm": mean, "median_migration_factor_per_mm": median}
        if (sample / "yarn_true.csv").is_file():
            # the same analysis on the truth fibres and truth yarn, for comparison
            chain.cli("ct2fibre", ["migration", str(sample / "fibres_true.csv"), "--yarn",
                                   str(sample / "yarn_true.csv"), "--out", str(out / "migration_true.csv")])
            _, tmean, tmedian = _k_stats(out / "migration_true.csv")
            info.update(true_mean_migration_factor_per_mm=tmean, true_median_migration_factor_per_mm=tmedian)
        return info

    chain.stage("migration", do_migration)

    def do_model():
        chain.cli("ct2fibre", ["model", str(out / "fibres.csv"), "--out", str(out / "model")])
        with np.load(out / "model" / "model.npz") as m:
            return {"fibres": int(len(m["fibre_ids"])), "nodes": int(len(m["nodes_m"])),
                    "elements": int(len(m["elements"])), "bottom_nodes": int(len(m["bottom_nodes"])),
                    "top_nodes": int(len(m["top_nodes"]))}

    chain.stage("model", do_model)

    if not args.no_solve:
        strain = 0.02 if args.quick else args.strain
        for rotation in ("restricted", "free"):
            def do_solve(rotation=rotation):
                scene = out / f"yarn_tension_{rotation}.toml"
                scene.write_text(_scene_toml(out / "model" / "model.npz", rotation, strain, args.friction,
                                             args.mass_scaling, voxel))
                res = out / f"results_{rotation}"
                chain.cli("solver", ["run", str(scene), "--out", str(res)])
                return _history(res)

            chain.stage(f"yarn-tension-{rotation}", do_solve)

    st = chain.summary["stages"]
    if "yarn-tension-restricted" in st and "yarn-tension-free" in st:
        free = st["yarn-tension-free"].get("initial_slope_N")
        if free:
            # the study's finding: restricting the end rotation stiffens the yarn
            chain.summary["restricted_over_free_initial_slope"] = (
                st["yarn-tension-restricted"].get("initial_slope_N", math.nan) / free)
    chain.summary["run_time_s"] = round(time.perf_counter() - t_all, 2)
    _write_report(out, chain.summary)
    print(f"[demo] done in {chain.summary['run_time_s']:.1f} s; report: {out / 'demo_report.md'}")
    return 0


def _write_report(out: Path, summary: dict) -> None:
    from .._shared.atomic import atomic_write_text

    lines = ["# ct2fibre demo", "", f"Sample: `{summary.get('sample')}`, voxel {summary.get('voxel_um')} μm.", "",
             "Demo-scale settings (the study's values suit a 15 mm yarn, not a 0.26 mm sample): "
             + ", ".join(f"{k} = {_fmt(v)}" for k, v in summary.get("settings", {}).items()) + ".", "",
             "| stage | result | run time (s) |", "|---|---|---|"]
    for name, info in summary["stages"].items():
        shown = ", ".join(f"{k} = {_fmt(v)}" for k, v in info.items()
                          if k != "run_time_s" and not isinstance(v, (dict, list)))
        lines.append(f"| {name} | {shown} | {info['run_time_s']:.2f} |")
    if "restricted_over_free_initial_slope" in summary:
        lines += ["", f"Initial stiffness, end rotation restricted / free: "
                  f"{summary['restricted_over_free_initial_slope']:.3g}."]
    lines += ["", "Files: stitched.tif, stitch.json, mask.tif, yarn.csv, fibres.csv, migration.csv, model/, "
              "results_restricted/, results_free/ (each with history.csv and report.md).", ""]
    atomic_write_text(out / "demo_report.md", "\n".join(lines))
    atomic_write_text(out / "demo_summary.json", json.dumps(summary, indent=2, default=str))
