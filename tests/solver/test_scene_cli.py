"""``solver run scene.toml --out RESULTS`` and ``--resume`` through the CLI entry point."""

from __future__ import annotations

from pathlib import Path

from solver._cli import main

SCENE = """
name = "cli"
[geometry]
fibre_radius_um = 5
element_length_um = 50
[geometry.helix]
n_fibres = 1
length_um = 500
twist_turns_per_cm = 0
[load]
kind = "fibre-tension"
strain = 0.005
mass_scaling = 1e4
[output]
history = ["force"]
frames = 0
records = 5
renders = false
"""


def test_cli_run_writes_the_results_folder_and_resume_of_a_complete_run(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    out = tmp_path / "res"
    assert main(["run", str(scene), "--out", str(out), "--no-progress"]) == 0
    assert (out / "history.csv").read_text().startswith("time_s,strain,force_N")
    assert "complete" in capsys.readouterr().out
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0


def test_cli_bad_scene_exits_nonzero_with_the_key(tmp_path, capsys):
    scene = tmp_path / "bad.toml"
    scene.write_text(SCENE.replace('kind = "fibre-tension"', 'kind = "fibre-tensile"'))
    code = main(["run", str(scene), "--out", str(tmp_path / "r"), "--no-progress"])
    assert code != 0
    err = capsys.readouterr().err
    assert "[load] kind" in err and "yarn-tension" in err
    assert not (tmp_path / "r").exists()


def test_cli_non_empty_results_folder_is_refused(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    out = tmp_path / "res"
    out.mkdir()
    (out / "x").write_text("")
    assert main(["run", str(scene), "--out", str(out), "--no-progress"]) != 0
    assert "not empty" in capsys.readouterr().err
    assert Path(out / "x").exists()


def test_cli_progress_bar_shows_the_energy_balance(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    assert main(["run", str(scene), "--out", str(tmp_path / "res")]) == 0
    err = capsys.readouterr().err  # (tqdm writes to stderr)
    assert "solver run" in err and "strain 0.5 %" in err and "energy error" in err
    assert "dt_safety lowered" not in err  # (a clean run: the guard leaves it alone)


def test_run_scene_on_record_reports_each_record(tmp_path):
    from solver.scenes import run_scene

    seen = []
    res = run_scene(SCENE_DICT, tmp_path / "res", on_record=seen.append)
    assert res.status == "complete" and len(seen) == 6  # (record 0 and the 5 records)
    assert [round(d["strain"], 6) for d in seen][-1] == 0.005
    assert all(d["energy_balance_error"] < 1e-3 and d["dt_safety"] == 0.8 for d in seen)
    assert seen[0]["strain_label"] == "strain"


SCENE_DICT = {"name": "cli", "geometry": {"fibre_radius_um": 5, "element_length_um": 50,
                                          "helix": {"n_fibres": 1, "length_um": 500, "twist_turns_per_cm": 0}},
              "load": {"kind": "fibre-tension", "strain": 0.005, "mass_scaling": 1e4},
              "output": {"history": ["force"], "frames": 0, "records": 5, "renders": False}}
