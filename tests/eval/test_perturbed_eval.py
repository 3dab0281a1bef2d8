"""``adqn eval --perturb``: a run in a cell that differs from what it believes, recorded as such."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from adqn.cli.main import main
from adqn.eval.cases import CASES_DIR, read_index


def _one_case(tmp_path: Path, name: str) -> Path:
    index = read_index(CASES_DIR)
    entry = next(e for e in index.cases if e.name == name)
    folder = tmp_path / "one"
    folder.mkdir()
    shutil.copy(CASES_DIR / entry.file, folder / entry.file)
    one = index.model_copy(update={"cases": (entry,), "total_objects": entry.objects})
    (folder / "index.json").write_text(one.model_dump_json(indent=2))
    return folder


def test_a_perturbed_run_is_recorded_in_results_and_report(tmp_path: Path) -> None:
    out = tmp_path / "ev"
    argv = ["eval", "--cases", str(_one_case(tmp_path, "case-10-adhesive")), "--method", "heuristic"]
    argv += ["--runs", "1", "--workers", "1", "--timing-repeats", "0", "--strip-cases", "0", "--no-progress"]
    argv += ["--perturb", "camera_mm=3", "--perturb", "depth_noise=2", "--out", str(out)]
    assert main(argv) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["perturbation"] == "camera_mm=3 depth_noise=2"
    assert results["config"]["perturbation"] == {"camera_mm": 3.0, "depth_noise": 2.0}
    assert (
        "Perturbed cell (`adqn eval --perturb`): camera_mm=3 depth_noise=2."
        in (out / "report.md").read_text()
    )
    assert results["results"][0]["runs"] == 1


@pytest.mark.parametrize(
    ("items", "words"),
    [
        (["--perturb", "camera_cm=3"], "unknown perturbation key(s) ['camera_cm']; valid keys: camera_mm in"),
        (["--perturb", "tilt_deg=50"], "tilt_deg=50 is out of range [0, 40]"),
        (["--perturb", "tilt_deg=5", "--perturb", "tilt_deg=6"], "'tilt_deg' is given twice"),
    ],
)
def test_a_bad_perturbation_is_refused_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], items: list[str], words: str
) -> None:
    code: object
    try:
        code = main(["eval", "--method", "heuristic", "--out", str(tmp_path / "ev"), *items])
    except SystemExit as exit_:  # argparse's own refusal of an item
        code = exit_.code
    assert code == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "ev").exists()
