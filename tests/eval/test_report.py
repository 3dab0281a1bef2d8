"""Reports from hand-made runs: Table 2 numbers, VPG's metrics, per-case rows and every output file."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from adqn.eval.metrics import (
    ActionRecord,
    RunRecord,
    compute_metrics,
    picks_per_hour_by_run,
    success_rate_by_run,
)
from adqn.eval.report import (
    MethodResult,
    paper_table2_markdown,
    per_case,
    read_paper_results,
    summarize,
    table2_markdown,
    vpg_markdown,
    write_report,
)
from adqn.eval.runs import RunOutcome, StepLog, read_run_records


def _a(primitive: str, success: bool, motion: float = 10.0) -> ActionRecord:
    return ActionRecord(primitive=primitive, success=success, motion_time=motion, inference_time=0.5)


def _outcomes() -> list[RunOutcome]:
    """Method "m": case A (2 objects) run twice, case B (3 objects) once; method "n": case A once."""
    a0 = RunRecord("A", 2, [_a("grasp", True), _a("grasp", True)], run=0)
    a1 = RunRecord(
        "A", 2, [_a("shift", True), _a("grasp", False), _a("grasp", True), _a("grasp", False)], run=1
    )
    b0 = RunRecord("B", 3, [_a("grasp", True), _a("grasp", True), _a("grasp", True)], objects_lost=0, run=0)
    n0 = RunRecord("A", 2, [_a("grasp", False), _a("grasp", False)], objects_lost=1, run=0)
    frame = np.full((20, 30, 3), 90, np.uint8)
    return [
        RunOutcome("m", "paper", 0, a0, "cleared", frames=[frame, frame]),
        RunOutcome("m", "paper", 0, a1, "action-limit"),
        RunOutcome("m", "paper", 1, b0, "cleared"),
        RunOutcome("n", "paper", 0, n0, "sim-error", error="ValueError: test"),
    ]


def _logged_outcomes() -> list[RunOutcome]:
    """:func:`_outcomes` with one logged step per recorded action, as the protocol writes them."""
    outcomes = _outcomes()
    for outcome in outcomes:
        outcome.steps = [
            StepLog(a.primitive, a.success, (1, 2), 3, 0.5, a.motion_time, a.inference_time, 0, 0, None)
            for a in outcome.record.actions
        ]
    return outcomes


def test_picks_per_hour_per_pass() -> None:
    records = [o.record for o in _outcomes() if o.method == "m"]
    # Pass 0: runs a0 + b0, 5 picks in 5 actions of 10.5 s; pass 1: run a1, 1 pick in 4 actions.
    rates = picks_per_hour_by_run(records)
    assert rates == pytest.approx({0: 3600 * 5 / 52.5, 1: 3600 * 1 / 42.0})


def test_table2_rows_and_the_papers_column() -> None:
    results = summarize(_outcomes())
    assert [(r.suite, r.metrics.method) for r in results] == [("paper", "m"), ("paper", "n")]
    m, n = results
    assert m.ends == {"cleared": 2, "action-limit": 1}
    assert n.ends == {"sim-error": 1}
    rates = [3600 * 5 / 52.5, 3600 / 42.0]
    assert m.hourly_std == pytest.approx(float(np.std(rates, ddof=1)))
    table = table2_markdown(results)
    lines = {line.split(" | ")[0].lstrip("| "): line for line in table.splitlines()}
    assert "| m | n | ADQN (paper) |" in table.splitlines()[0]
    # m: objects 1.5 + 3 = 4.5 of 5 -> 90.0 %; mean time 10.5 s; 6 picks in 9 actions.
    assert lines["Objects (of 5, mean per pass)"].endswith("| 4.5 | 0.0 | 133 |")
    # Pass 0 picked 5 of 5 objects, pass 1 (case A only) 1 of 2: the spread across seeds.
    assert m.success_by_run == pytest.approx({0: 1.0, 1: 0.5})
    assert m.success_std == pytest.approx(float(np.std([1.0, 0.5], ddof=1)))
    assert lines["Success rate (%)"].endswith(f"| 90.0 ± {100 * m.success_std:.1f} | 0.0 ± 0.0 | 90.4 |")
    assert lines["Mean time (s)"].endswith("| 10.50 | 10.50 | 11.5 |")
    assert f"| {3600 / 10.5 * 6 / 9:.0f} ± {m.hourly_std:.0f} |" in lines["Efficiency (per hour)"]
    assert lines["Actions (all runs)"].endswith("| 9 | 2 | 5.39 k |")
    assert lines["Objects lost (all runs)"].endswith("| 0 | 1 | – |")
    assert lines["Runs (cleared / ended by a simulator error)"].endswith("| 3 (2 / 0) | 1 (0 / 1) | – |")


def test_vpg_table_and_per_case_rows() -> None:
    outcomes = _outcomes()
    vpg = vpg_markdown(summarize(outcomes), published=True)
    # m: a1 not completed -> 2 of 3 runs; grasp success and action efficiency 100 % over a0 and b0.
    assert "| m | 66.7 | 100.0 | 100.0 | 0 | 3 |" in vpg
    assert "| VPG (VPG paper) | 82.7 | 77.2 | 60.1 | – | – |" in vpg
    rows = {(r.method, r.case): r for r in per_case(outcomes)}
    assert rows[("m", "A")].picks == pytest.approx(1.5)
    assert rows[("m", "A")].success_rate == pytest.approx(0.75)
    assert rows[("m", "A")].actions == pytest.approx(3.0)
    assert rows[("m", "A")].vpg_completion == pytest.approx(0.5)
    assert rows[("n", "A")].objects_lost == pytest.approx(1.0)


def test_write_report_writes_every_output(tmp_path: Path) -> None:
    files = write_report(_outcomes(), tmp_path / "out", info={"command_line": "adqn eval --quick"})
    names = sorted(f.name for f in files)
    assert names == [
        "methods.png",
        "metrics.csv",
        "paper-m-A.png",  # the contact sheet of the one run that kept pictures, under sheets/
        "per_case.csv",
        "report.md",
        "results.json",
        "runs.jsonl",
        "strip.png",
    ]
    out = tmp_path / "out"
    document = json.loads((out / "results.json").read_text())
    assert document["command_line"] == "adqn eval --quick"
    assert [r["method"] for r in document["results"]] == ["m", "n"]
    assert document["results"][0]["success_rate"] == pytest.approx(0.9)
    with (out / "metrics.csv").open() as handle:
        assert [row["method"] for row in csv.DictReader(handle)] == ["m", "n"]
    with (out / "per_case.csv").open() as handle:
        assert len(list(csv.DictReader(handle))) == 3
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert [r["end"] for r in runs] == ["cleared", "action-limit", "cleared", "sim-error"]
    assert runs[3]["error"] == "ValueError: test"
    chart = cv2.imread(str(out / "methods.png"))
    assert chart is not None and chart.shape[0] > 100
    strip = cv2.imread(str(out / "strip.png"))
    assert strip is not None and strip.shape[1] >= 2 * 30  # the one run with two pictures
    report = (out / "report.md").read_text()
    assert "Table 2" in report and "## Per case" in report and "| paper | m | A | 2 | 2 |" in report


def test_results_json_and_runs_jsonl_read_back_into_the_same_figures(tmp_path: Path) -> None:
    outcomes = _logged_outcomes()
    write_report(outcomes, tmp_path, info={})
    document = json.loads((tmp_path / "results.json").read_text())
    read = [MethodResult.from_dict(row) for row in document["results"]]
    assert read == summarize(outcomes)
    records = read_run_records(tmp_path / "runs.jsonl")
    assert sorted(records) == [("paper", "m"), ("paper", "n")]
    assert success_rate_by_run(records[("paper", "m")]) == pytest.approx(read[0].success_by_run)
    assert compute_metrics("m", records[("paper", "m")]) == read[0].metrics


def test_paper_results_read_back_and_an_old_file_gets_its_spread_from_runs_jsonl(tmp_path: Path) -> None:
    outcomes = _logged_outcomes()
    write_report(outcomes, tmp_path, info={})
    assert read_paper_results(tmp_path / "results.json") == summarize(outcomes)
    # A results.json written before the success-rate spread was recorded.
    document = json.loads((tmp_path / "results.json").read_text())
    for row in document["results"]:
        del row["success_rate_by_run"]
    (tmp_path / "results.json").write_text(json.dumps(document))
    assert read_paper_results(tmp_path / "results.json") == summarize(outcomes)
    with pytest.raises(FileNotFoundError, match="adqn eval --out"):
        read_paper_results(tmp_path / "missing.json")


def test_the_papers_own_table_2_has_every_column() -> None:
    table = paper_table2_markdown().splitlines()
    assert table[0] == "|  | Q-Learning | DQN | Grasping-Only | VPG-Target | ADQN (Ours) |"
    assert "| Success rate (%) | 41.5 | 52.3 | 55.7 | 65.3 | 90.4 |" in table
    assert "| Efficiency (per hour) | 102 ± 5 | 135 ± 3 | 150 ± 4 | 183 ± 5 | 282 ± 3 |" in table
