"""`adqn train --actors` and `adqn eval --ray-address` at the command line: Ray missing, bad options, and
evaluation on Ray giving the serial run's outcomes."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from adqn.cli.main import main
from tests.eval.test_suites import _one_case_folder

EXTRA = "pip install 'adqn[distributed]'"


def test_actors_without_ray_say_which_extra_to_install(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # what an install without the extra looks like
    assert main(["train", "--out", str(tmp_path / "run"), "--actors", "2"]) == 2
    error = capsys.readouterr().err
    assert "--actors" in error and EXTRA in error
    assert not (tmp_path / "run").exists()


def test_eval_on_ray_without_ray_says_which_extra_to_install(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)
    argv = ["eval", "--method", "random", "--ray-address", "local", "--out", str(tmp_path / "ev")]
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert "--ray-address" in error and EXTRA in error
    assert not (tmp_path / "ev").exists()


@pytest.mark.parametrize(
    ("flags", "says"),
    [
        (["--ray-address", "auto"], "--ray-address needs --actors N"),
        (["--actors", "-1"], "--actors must be 0"),
        (["--actors", "2", "--publish-every", "0"], "--publish-every must be at least 1"),
    ],
)
def test_impossible_actor_options_are_refused(
    flags: list[str], says: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["train", "--out", str(tmp_path / "run"), *flags]) == 2
    assert says in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def _runs_without_wall_times(out: Path) -> list[dict[str, Any]]:
    """runs.jsonl with the one wall-measured figure (each decision's inference time) taken out."""
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line.strip()]
    for run in runs:
        for step in run["steps"]:
            del step["inference_time"]
    return runs


def _table_rows(out: Path, names: tuple[str, ...]) -> list[str]:
    return [line for line in (out / "report.md").read_text().splitlines() if line.startswith(names)]


@pytest.mark.slow
def test_eval_on_two_workers_gives_the_serial_table(ray_cluster: ModuleType, tmp_path: Path) -> None:
    cases = _one_case_folder(tmp_path / "cases")
    argv = ["eval", "--suite", "paper", "--cases", str(cases), "--method", "random", "--method", "heuristic"]
    argv += ["--runs", "2", "--timing-repeats", "0", "--no-progress"]
    assert main([*argv, "--workers", "1", "--out", str(tmp_path / "serial")]) == 0
    assert main([*argv, "--workers", "2", "--out", str(tmp_path / "processes")]) == 0
    assert main([*argv, "--workers", "2", "--ray-address", "local", "--out", str(tmp_path / "ray")]) == 0

    serial = _runs_without_wall_times(tmp_path / "serial")
    assert len(serial) == 4
    # Every row of Table 2 that is not timed on the wall clock.
    rows = ("| Success rate", "| Completion", "| Actions", "| Objects", "| Shifts")
    assert len(_table_rows(tmp_path / "serial", rows)) >= 4
    for parallel in ("processes", "ray"):
        assert _runs_without_wall_times(tmp_path / parallel) == serial, parallel
        assert _table_rows(tmp_path / parallel, rows) == _table_rows(tmp_path / "serial", rows), parallel
