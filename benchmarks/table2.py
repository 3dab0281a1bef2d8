"""Table 2 from several `adqn eval` runs: each results.json's methods on the 30 test cases side by side,
then the paper's own Table 2.

Separate evaluations combine here when they used the same cases (scripted baselines with 10 runs per case,
trained models with fewer, say). A results.json written before the success rate's spread was recorded gets
it from the runs.jsonl beside it, with the same definition.

Usage: python benchmarks/table2.py runs/eval-scripted-10/results.json runs/eval-models/results.json
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from adqn.eval.metrics import success_rate_by_run
from adqn.eval.protocol import read_run_records
from adqn.eval.report import MethodResult, paper_table2_markdown, table2_markdown


def read_results(path: Path) -> list[MethodResult]:
    """The paper-suite methods of one results.json, each labelled with its runs per case."""
    if not path.is_file():
        raise SystemExit(f"no results at {path}: give the results.json an `adqn eval --out` folder holds")
    document = json.loads(path.read_text())
    runs = document.get("config", {}).get("runs")
    runs_file = path.parent / "runs.jsonl"
    records = read_run_records(runs_file) if runs_file.is_file() else {}
    results = []
    for row in document["results"]:
        if row["suite"] != "paper":
            continue
        result = MethodResult.from_dict(row)
        if not result.success_by_run and ("paper", result.metrics.method) in records:
            by_run = success_rate_by_run(records[("paper", result.metrics.method)])
            result = replace(result, success_by_run=by_run)
        label = f"{result.metrics.method} ({runs} runs/case)" if runs else result.metrics.method
        results.append(replace(result, metrics=replace(result.metrics, method=label)))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("results", nargs="+", type=Path, help="results.json files written by adqn eval")
    args = parser.parse_args()
    results = [r for path in args.results for r in read_results(path)]
    if not results:
        raise SystemExit("none of these files holds results on the paper's test cases")
    totals = {r.metrics.objects_total for r in results}
    if len(totals) > 1:
        raise SystemExit(f"these evaluations used different cases ({sorted(totals)} objects): not comparable")
    print(table2_markdown(results))
    print("The paper's own Table 2 (V-REP, UR5):\n")
    print(paper_table2_markdown())


if __name__ == "__main__":
    main()
