"""``solver run scene.toml --out RESULTS`` (and ``solver run --resume RESULTS``)."""

from __future__ import annotations

import argparse
import logging

from ct2fibre._shared.errors import InputError

HELP = "run a scene (TOML) into a results folder; --resume continues an interrupted run"
DESCRIPTION = (
    "Run the scene named in a TOML file (see DESIGN.md, Scenes) and write RESULTS/history.csv, "
    "per-fibre tables, VTK frames, checkpoints and RESULTS/report.md as the run goes. Sweeps "
    "(friction-study, [sweep] grids, SVE replicates) run as dask.distributed tasks on a LocalCluster "
    "or on --scheduler ADDRESS. An interrupted run continues with `solver run --resume RESULTS`."
)

logger = logging.getLogger(__name__)


def add_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", nargs="?", help="scene .toml file (not needed with --resume)")
    parser.add_argument("--out", metavar="RESULTS", help="results folder (new or empty)")
    parser.add_argument("--resume", metavar="RESULTS", help="continue the run in RESULTS from its last checkpoint")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="dask.distributed scheduler for sweeps (default: a LocalCluster on this machine)")
    parser.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes for sweeps")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from solver.scenes import run_scene

    if args.resume and args.out and args.out != args.resume:
        raise InputError("give either --out RESULTS (new run) or --resume RESULTS, not both")
    if not args.resume and not (args.scene and args.out):
        raise InputError("usage: solver run scene.toml --out RESULTS   or   solver run --resume RESULTS")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be ≥ 1, got {args.workers}")
    out = args.resume or args.out
    bar = None
    progress = on_record = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=1000, unit="‰", desc="solver run", leave=True)

        def progress(frac: float) -> None:
            bar.n = int(round(1000 * frac))
            bar.refresh()

        def on_record(d: dict) -> None:  # the energy balance beside the bar: a long run shows how it goes
            post = f"{d['strain_label']} {100 * d['strain']:.1f} %, energy error {100 * d['energy_balance_error']:.2f} %"
            if d["projected_energy_balance_error"] == d["projected_energy_balance_error"]:  # (not NaN)
                post += f" (at the end: {100 * d['projected_energy_balance_error']:.2f} %)"
            if d["dt_safety_reductions"]:
                post += f", dt_safety lowered to {d['dt_safety']:.3g}"
            bar.set_postfix_str(post, refresh=True)

    try:
        res = run_scene(args.scene, out, resume=bool(args.resume), scheduler=args.scheduler,
                        n_workers=args.workers, progress=progress, on_record=on_record)
    finally:
        if bar is not None:
            bar.close()
    print(f"{res.status}: {res.report_path}")
    if res.status != "complete":
        print(f"diagnosis: {res.diagnosis}")
        return 1
    return 0
