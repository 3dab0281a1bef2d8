"""Table 2 from several `adqn eval` runs: each results.json's methods on the 30 test cases side by side,
then the paper's own Table 2.

Separate evaluations combine here when they used the same cases (scripted baselines with 10 runs per case,
trained models with fewer, say).

Usage: python benchmarks/table2.py runs/eval-scripted-10/results.json runs/eval-models/results.json
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from adqn.eval.report import MethodResult, paper_table2_markdown, read_paper_results, table2_markdown


def read_results(path: Path) -> list[MethodResult]:
    """The paper-suite methods of one results.json, each labelled with its runs per case."""
    try:
        results = read_paper_results(path)
    except FileNotFoundError as err:
        raise SystemExit(str(err)) from err
    # One pass is one run of every case, so the passes are the runs per case.
    labelled = []
    for r in results:
        label = f"{r.metrics.method} ({len(r.hourly_by_run)} runs/case)"
        labelled.append(replace(r, metrics=replace(r.metrics, method=label)))
    return labelled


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
