"""`adqn sim cases`: a case folder from a user's own objects that `adqn eval --cases` runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adqn.cli.main import main
from adqn.eval.cases import load_cases
from adqn.sim.scene import Scene
from tests.sim.test_object_files import write_box_urdf, write_mesh_urdf


@pytest.fixture
def parts(tmp_path: Path) -> Path:
    """A folder of two parts: a box-collision URDF and a URDF whose mesh has another name."""
    folder = tmp_path / "parts"
    folder.mkdir()
    write_box_urdf(folder / "block.urdf", size=(0.05, 0.03, 0.04), mass=0.05)
    (folder / "widget").mkdir()
    write_mesh_urdf(folder / "widget")
    return folder


def test_sim_cases_builds_a_folder_that_eval_runs(
    parts: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cases = tmp_path / "cases"
    argv = ["sim", "cases", "--objects", str(parts), "--n", "2", "--per-case", "2", "--out", str(cases)]
    assert main(argv) == 0
    index = json.loads((cases / "index.json").read_text())
    assert [c["name"] for c in index["cases"]] == ["case-00-clutter", "case-01-clutter"]
    assert index["split"] == "test" and index["total_objects"] == 4
    scene = json.loads((cases / "case-00-clutter.json").read_text())
    files = {obj["spec"]["file"] for obj in scene["objects"]}
    assert files <= {"objects/00-block/block.urdf", "objects/01-widget/widget.urdf"}  # relative, copied
    assert (cases / "objects" / "01-widget" / "meshes" / "shell.obj").is_file()
    moved = tmp_path / "moved"
    cases.rename(moved)  # the folder carries its objects
    assert [len(c.scene.objects) for c in load_cases(moved)] == [2, 2]
    assert len(Scene.load(moved / "case-01-clutter.json").objects) == 2  # what `pick-loop --scene` reads
    out = tmp_path / "eval"
    run = ["eval", "--cases", str(moved), "--method", "heuristic", "--runs", "1", "--workers", "1"]
    assert (
        main([*run, "--timing-repeats", "0", "--strip-cases", "0", "--no-progress", "--out", str(out)]) == 0
    )
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert [r["case"] for r in runs] == ["case-00-clutter", "case-01-clutter"]
    assert all(r["repeated_failures"] == 0 for r in runs)
    assert "Repeated failures" in (out / "report.md").read_text()
    assert "wrote 2 cases" in capsys.readouterr().out


def test_sim_cases_refuses_what_it_cannot_build(
    parts: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "cases")
    assert main(["sim", "cases", "--objects", str(parts), "--kind", "packed", "--out", out]) == 2
    assert "use clutter, adhesive or stack" in capsys.readouterr().err
    wide = write_box_urdf(tmp_path / "plate.urdf", size=(0.2, 0.12, 0.01))
    assert main(["sim", "cases", "--objects", str(wide), "--out", out]) == 2
    assert "120 mm wide in every pose, over 85 mm; give a smaller --scale" in capsys.readouterr().err
    assert main(["sim", "cases", "--objects", str(tmp_path / "none.urdf"), "--out", out]) == 2
    assert "not a folder, a .urdf or a mesh" in capsys.readouterr().err
