"""Benchmark reports: Table 2 of the paper, VPG's metrics, per-case breakdown, JSON, CSV and pictures.

Written under one folder: ``report.md`` (tables), ``results.json`` (all numbers, how they were made),
``metrics.csv``, ``per_case.csv``, ``runs.jsonl`` (every run and action), ``methods.png``, ``strip.png``,
and for cases of the procedural shape families ``families.csv`` (success per family).
"""

from __future__ import annotations

import csv
import json
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from adqn.eval.cases import Suite
from adqn.eval.charts import bar_chart
from adqn.eval.families import family_markdown, family_rows
from adqn.eval.metrics import MethodMetrics, compute_metrics, picks_per_hour_by_run, success_rate_by_run
from adqn.eval.pictures import contact_sheets, image_strip, pictures_markdown
from adqn.eval.published import PAPER_ADQN, PAPER_ROWS, PAPER_TABLE2, VPG_PUBLISHED
from adqn.eval.runs import RunOutcome, read_run_records

SUITE_TITLES = {
    "paper": "Test cases, paper protocol",
    "vpg": "VPG's hard cases",
    "packed": "Packed tray cases, paper protocol",
    "unseen": "Unseen-shape cases, paper protocol",
}


@dataclass(frozen=True)
class MethodResult:
    """One method on one suite: Table 2's metrics and their spread over passes (one pass = one run of
    every case, each with its own seeds)."""

    suite: Suite
    metrics: MethodMetrics
    hourly_by_run: dict[int, float]
    ends: dict[str, int]  # how the runs ended: cleared, action-limit, sim-error, ...
    success_by_run: dict[int, float] = field(default_factory=dict)

    @property
    def success_std(self) -> float:
        """Standard deviation of the success rate over the passes (0 for a single pass)."""
        return _std(self.success_by_run.values())

    @property
    def hourly_std(self) -> float:
        """Standard deviation of picks per hour over the passes (0 for a single pass)."""
        return _std(self.hourly_by_run.values())

    @classmethod
    def from_dict(cls, row: dict[str, Any]) -> MethodResult:
        """Read back what :meth:`to_dict` wrote (a row of results.json)."""
        names = {f.name for f in fields(MethodMetrics)}
        return cls(
            suite=row["suite"],
            metrics=MethodMetrics(**{k: v for k, v in row.items() if k in names}),
            hourly_by_run={int(k): float(v) for k, v in row["picks_per_hour_by_run"].items()},
            ends={str(k): int(v) for k, v in row["ends"].items()},
            success_by_run={int(k): float(v) for k, v in row.get("success_rate_by_run", {}).items()},
        )

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form."""
        return {
            "suite": self.suite,
            **self.metrics.to_dict(),
            "picks_per_hour_std": self.hourly_std,
            "picks_per_hour_by_run": self.hourly_by_run,
            "success_rate_std": self.success_std,
            "success_rate_by_run": self.success_by_run,
            "ends": self.ends,
        }


@dataclass(frozen=True)
class CaseRow:
    """One method on one case, averaged over its runs."""

    suite: Suite
    method: str
    case: str
    objects: int
    runs: int
    picks: float
    success_rate: float
    actions: float
    objects_lost: float
    vpg_completion: float


def summarize(
    outcomes: Sequence[RunOutcome], *, inference: Mapping[str, float] | None = None
) -> list[MethodResult]:
    """Metrics of every (suite, method) present, in the order the outcomes list them.

    Args:
        outcomes: the runs.
        inference: each method's decision time timed apart from the runs, s
            (:mod:`adqn.eval.inference_timing`); a method without one uses the times its runs measured.
    """
    inference = inference or {}
    groups: dict[tuple[Suite, str], list[RunOutcome]] = {}
    for o in outcomes:
        groups.setdefault((o.suite, o.method), []).append(o)
    results = []
    for (suite, method), group in groups.items():
        records = [o.record for o in group]
        ends: dict[str, int] = dict(Counter(str(o.end) for o in group))
        timed = inference.get(method)
        results.append(
            MethodResult(
                suite,
                compute_metrics(method, records, inference_time=timed),
                picks_per_hour_by_run(records, inference_time=timed),
                ends,
                success_rate_by_run(records),
            )
        )
    return results


def per_case(outcomes: Sequence[RunOutcome]) -> list[CaseRow]:
    """The per-case breakdown, in the order the outcomes list them."""
    groups: dict[tuple[Suite, str, str], list[RunOutcome]] = {}
    for o in outcomes:
        groups.setdefault((o.suite, o.method, o.record.case), []).append(o)
    rows = []
    for (suite, method, case), group in groups.items():
        records = [o.record for o in group]
        m = records[0].objects
        picks = float(np.mean([r.picks for r in records]))
        rows.append(
            CaseRow(
                suite=suite,
                method=method,
                case=case,
                objects=m,
                runs=len(records),
                picks=picks,
                success_rate=picks / m,
                actions=float(np.mean([len(r.actions) for r in records])),
                objects_lost=float(np.mean([r.objects_lost for r in records])),
                vpg_completion=float(np.mean([r.vpg_completed() for r in records])),
            )
        )
    return rows


def read_paper_results(path: Path) -> list[MethodResult]:
    """The paper-suite results of an ``adqn eval`` results.json, in its order (see :func:`read_results`).

    Raises:
        FileNotFoundError: if there is no file at ``path``.
    """
    return [r for r in read_results(path) if r.suite == "paper"]


def read_results(path: Path) -> list[MethodResult]:
    """Every suite's results of an ``adqn eval`` results.json, in its order.

    A results.json written before the success rate's spread was recorded gets it from the runs.jsonl
    beside it, with the same definition.

    Raises:
        FileNotFoundError: if there is no file at ``path``.
    """
    if not path.is_file():
        raise FileNotFoundError(
            f"no results at {path}: give the results.json an `adqn eval --out` folder holds"
        )
    runs_file = path.parent / "runs.jsonl"
    records = read_run_records(runs_file) if runs_file.is_file() else {}
    results = []
    for row in json.loads(path.read_text())["results"]:
        result = MethodResult.from_dict(row)
        key = (result.suite, result.metrics.method)
        if not result.success_by_run and key in records:
            by_run = success_rate_by_run(records[key])
            result = replace(result, success_by_run=by_run)
        results.append(result)
    return results


def table2_markdown(results: Sequence[MethodResult], *, paper_column: bool = True) -> str:
    """Table 2 of the paper for these methods (methods as columns), the paper's ADQN beside them."""
    header = ["", *[r.metrics.method for r in results]] + (["ADQN (paper)"] if paper_column else [])
    total = results[0].metrics.objects_total if results else 0
    lines = [_row(header), _row(["---"] * len(header))]

    def add(label: str, values: list[str], paper: str = "–") -> None:
        lines.append(_row([label, *values] + ([paper] if paper_column else [])))

    ms = [r.metrics for r in results]
    add("Actions (all runs)", [_thousands(m.actions) for m in ms], PAPER_ADQN["actions"])
    add(f"Objects (of {total}, mean per pass)", [f"{m.objects_picked_per_runset:.1f}" for m in ms], "133")
    add(
        "Success rate (%)",
        [f"{100 * m.success_rate:.1f} ± {100 * r.success_std:.1f}" for m, r in zip(ms, results, strict=True)],
        PAPER_ADQN["success"],
    )
    add("Mean time (s)", [f"{m.mean_time_per_action:.2f}" for m in ms], PAPER_ADQN["time"])
    add(
        "Efficiency (per hour)",
        [f"{m.picks_per_hour:.0f} ± {r.hourly_std:.0f}" for m, r in zip(ms, results, strict=True)],
        PAPER_ADQN["hourly"],
    )
    add("Grasp efficiency (picks / actions, %)", [f"{100 * m.grasp_efficiency:.1f}" for m in ms])
    add("Motion / inference time (s)", [f"{m.mean_motion_time:.2f} / {_inference(m)}" for m in ms])
    add("Completion (runs clearing the case, %)", [f"{100 * m.vpg_completion:.1f}" for m in ms])
    add("Shifts per action", [f"{m.shifts_per_action:.2f}" for m in ms])
    add("Shifts that changed the scene (%)", [_changed(m) for m in ms])
    add("Objects lost (all runs)", [str(m.objects_lost) for m in ms])
    repeats = [f"{m.repeated_failures} ({m.runs_with_repeated_failures})" for m in ms]
    add("Repeated failures: 3rd+ failed grasp at a spot (runs with any)", repeats)
    add("Runs (cleared / ended by a simulator error)", [_runs(r) for r in results])
    return "\n".join(lines) + "\n"


def paper_table2_markdown() -> str:
    """The paper's own Table 2, every column, as printed (V-REP with a UR5, not this simulator)."""
    header = ["", *PAPER_TABLE2]
    lines = [_row(header), _row(["---"] * len(header))]
    for i, label in enumerate(PAPER_ROWS):
        lines.append(_row([label, *[column[i] for column in PAPER_TABLE2.values()]]))
    return "\n".join(lines) + "\n"


def vpg_markdown(results: Sequence[MethodResult], *, published: bool) -> str:
    """VPG's metrics (completion, grasp success, action efficiency), VPG's own results below if asked."""
    lines = [
        _row(["method", "completion %", "grasp success %", "action efficiency %", "objects lost", "runs"])
    ]
    lines.append(_row(["---"] * 6))
    for r in results:
        m = r.metrics
        cells = [100 * m.vpg_completion, 100 * m.vpg_grasp_success, 100 * m.vpg_action_efficiency]
        lines.append(_row([m.method, *[f"{v:.1f}" for v in cells], str(m.objects_lost), str(m.runs)]))
    if published:
        for name, *values in VPG_PUBLISHED:
            lines.append(_row([name, *[f"{v:.1f}" for v in values], "–", "–"]))
    return "\n".join(lines) + "\n"


def per_case_markdown(rows: Sequence[CaseRow]) -> str:
    """The per-case breakdown as a markdown table."""
    lines = [
        _row(
            [
                "suite",
                "method",
                "case",
                "m",
                "runs",
                "picks",
                "success %",
                "actions",
                "lost",
                "VPG completed %",
            ]
        )
    ]
    lines.append(_row(["---"] * 10))
    for c in rows:
        cells = [c.suite, c.method, c.case, str(c.objects), str(c.runs), f"{c.picks:.1f}"]
        cells += [f"{100 * c.success_rate:.0f}", f"{c.actions:.1f}", f"{c.objects_lost:.1f}"]
        lines.append(_row([*cells, f"{100 * c.vpg_completion:.0f}"]))
    return "\n".join(lines) + "\n"


def _std(values: Iterable[float]) -> float:
    """Sample standard deviation; 0 for fewer than two values."""
    items = list(values)
    return float(np.std(items, ddof=1)) if len(items) > 1 else 0.0


def _inference(m: MethodMetrics) -> str:
    """The inference figure Table 2 used, marked when it was measured during the runs."""
    return f"{m.mean_inference_time:.3f}" + ("" if m.inference_timed_apart else " (in runs)")


def _changed(m: MethodMetrics) -> str:
    return f"{100 * m.shifts_changed_scene:.0f} (of {m.shifts})" if m.shifts else "– (no shifts)"


def _runs(result: MethodResult) -> str:
    ends = result.ends
    return f"{result.metrics.runs} ({ends.get('cleared', 0)} / {ends.get('sim-error', 0)})"


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _thousands(n: int) -> str:
    return f"{n / 1000:.2f} k" if n >= 1000 else str(n)


def write_report(
    outcomes: Sequence[RunOutcome],
    out: Path,
    *,
    info: dict[str, object],
    inference: Mapping[str, float] | None = None,
    inference_how: str | None = None,
) -> list[Path]:
    """Write every output of a benchmark run into ``out``; returns the files written.

    Args:
        outcomes: the runs, as :func:`adqn.eval.protocol.evaluate` returns them.
        out: the output folder (created).
        info: how the run was made (command, configuration, wall time, perturbation), into results.json.
        inference: each method's decision time timed apart from the runs (see :func:`summarize`).
        inference_how: how those were measured, in words (said under each Table 2).
    """
    out.mkdir(parents=True, exist_ok=True)
    results, cases = summarize(outcomes, inference=inference), per_case(outcomes)
    suites: list[Suite] = list(dict.fromkeys(r.suite for r in results))
    written: list[Path] = []
    perturbed = info.get("perturbation") or "none"  # adqn.sim.perturb: what the cell got wrong
    sections = ["# Benchmark", "", f"Perturbed cell (`adqn eval --perturb`): {perturbed}.", ""]
    for suite in suites:
        mine = [r for r in results if r.suite == suite]
        n_cases = len({c.case for c in cases if c.suite == suite})
        title = f"{SUITE_TITLES.get(suite, suite)}: {n_cases} cases, {mine[0].metrics.objects_total} objects"
        sections += [f"## {title}", ""]
        table = table2_markdown(mine, paper_column=suite == "paper")
        sections += ["Table 2 of the paper:", "", table, _TABLE2_NOTES, ""]
        if inference_how:
            sections += [f"Inference time in Table 2: {inference_how}.", ""]
        if suite == "paper":
            sections += ["The paper's own Table 2 (V-REP, UR5), for comparison:", "", paper_table2_markdown()]
        sections += ["VPG's metrics:", "", vpg_markdown(mine, published=suite == "vpg"), ""]
        suffix = "" if suite == "paper" else f"-{suite}"
        chart = out / f"methods{suffix}.png"
        written.append(bar_chart([r.metrics for r in mine], [r.hourly_std for r in mine], chart, title=title))
        sections += [f"![{title}: shares and picks per hour]({chart.name})", ""]
    families = family_rows(outcomes)
    if families:  # cases of the procedural shape families (the unseen-shape suite)
        sections += ["## Success by shape family", "", family_markdown(families)]
        written.append(_write_csv(out / "families.csv", [vars(r) for r in families]))
    sections += ["## Per case", "", per_case_markdown(cases)]
    strip = image_strip(outcomes, out / "strip.png")
    sheets = contact_sheets(outcomes, out / "sheets")
    sections += pictures_markdown(out, strip, sheets)
    written.append(_write(out / "report.md", "\n".join(sections)))
    document = {**info, "results": [r.to_dict() for r in results], "per_case": [vars(c) for c in cases]}
    written.append(_write(out / "results.json", json.dumps(document, indent=2) + "\n"))
    written.append(_write_csv(out / "metrics.csv", [_flat(r.to_dict()) for r in results]))
    written.append(_write_csv(out / "per_case.csv", [vars(c) for c in cases]))
    lines = [json.dumps(o.to_dict()) for o in outcomes]
    written.append(_write(out / "runs.jsonl", "\n".join(lines) + "\n"))
    return written + ([] if strip is None else [strip]) + sheets


_TABLE2_NOTES = (
    "Success rate = objects picked / objects to pick, averaged over runs; mean time = simulated motion "
    "time + inference time per action (one figure per method timed apart from the runs where said below); "
    "efficiency = successful picks per hour (± the standard "
    "deviation over passes, one pass = one run of every case). Completion = runs that picked every object "
    "without more than 10 failed or no-change actions in a row (VPG's rule); a shift changed the scene when "
    "an object moved more than 1 cm or left the workspace. The paper does not say what its Actions row "
    "counts: with 2 x m actions per run, 10 runs of 147 objects allow at most 2,940."
)


def _flat(row: dict[str, object]) -> dict[str, object]:
    return {key: value for key, value in row.items() if not isinstance(value, dict)}


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _write_csv(path: Path, rows: Sequence[dict[str, object]]) -> Path:
    with path.open("w", newline="") as handle:
        if rows:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    return path
