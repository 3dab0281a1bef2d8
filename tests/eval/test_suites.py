"""`adqn eval --suite`: unknown names refused with the valid list, an unbuilt suite refused with how to build
it, and one Table 2 per suite with shifts and an inference figure timed apart from the runs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import adqn.eval.cases as cases_module
from adqn.cli.main import main
from adqn.eval.cases import CASES_DIR, read_index

pytestmark = pytest.mark.slow


def _one_case_folder(folder: Path, name: str = "case-10-adhesive") -> Path:
    """A case folder in the committed format holding one committed case."""
    index = read_index(CASES_DIR)
    entry = next(e for e in index.cases if e.name == name)
    folder.mkdir()
    shutil.copy(CASES_DIR / entry.file, folder / entry.file)
    tiny = index.model_copy(update={"cases": (entry,), "total_objects": entry.objects})
    (folder / "index.json").write_text(tiny.model_dump_json(indent=2))
    return folder


def test_an_unknown_suite_is_refused_with_the_valid_ones(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["eval", "--suite", "hard", "--method", "random", "--out", "ev"])
    assert exit_info.value.code == 2
    error = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert len(error) == 1
    assert "--suite" in error[0] and all(f"'{s}'" in error[0] for s in ("paper", "vpg", "packed", "all"))


def test_an_unbuilt_packed_suite_says_how_to_build_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(cases_module, "PACKED_CASES_DIR", tmp_path / "packed", raising=False)
    assert main(["eval", "--suite", "packed", "--method", "random", "--out", str(tmp_path / "ev")]) == 2
    error = capsys.readouterr().err.strip()
    assert "--suite packed" in error and "not built" in error and "python -m adqn.eval.build_packed" in error
    assert not (tmp_path / "ev").exists()


def test_vpg_only_and_suite_are_refused_together(tmp_path: Path) -> None:
    argv = ["eval", "--suite", "paper", "--vpg-cases", "--vpg-only", "--method", "random"]
    assert main([*argv, "--out", str(tmp_path / "ev")]) == 2


def test_suite_paper_on_a_tiny_case_folder_writes_table_2_with_the_new_columns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cases = _one_case_folder(tmp_path / "cases")
    out = tmp_path / "ev"
    argv = ["eval", "--suite", "paper", "--cases", str(cases), "--method", "random", "--method", "heuristic"]
    argv += ["--runs", "1", "--workers", "1", "--timing-repeats", "3", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    report = (out / "report.md").read_text()
    for row in (
        "Success rate",
        "Completion",
        "Efficiency (per hour)",
        "Mean time",
        "Actions",
        "Objects",
        "Shifts per action",
        "Shifts that changed the scene",
    ):
        assert row in printed and row in report
    assert "Inference time in Table 2: median of 3 timed decisions" in report
    results = json.loads((out / "results.json").read_text())
    timing = results["inference_timing"]
    assert "median of 3 timed decisions" in timing["method"] and timing["cpu"]
    rows = {r["method"]: r for r in results["results"]}
    assert set(rows) == {"random", "heuristic"} and {r["suite"] for r in rows.values()} == {"paper"}
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    for name, row in rows.items():
        assert row["inference_timed_apart"]
        steps = [s for r in runs if r["method"] == name for s in r["steps"]]
        shifts = [s for s in steps if s["primitive"] == "shift"]
        assert row["shifts"] == len(shifts) and row["actions"] == len(steps)
        assert row["shifts_per_action"] == pytest.approx(len(shifts) / len(steps))
        changed = sum(s["scene_changed"] for s in shifts) / len(shifts) if shifts else 0.0
        assert row["shifts_changed_scene"] == pytest.approx(changed)
        motion = sum(s["sim_time"] for s in steps) / len(steps)
        assert row["mean_time_per_action"] == pytest.approx(motion + row["mean_inference_time"])
