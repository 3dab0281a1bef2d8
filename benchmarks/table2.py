"""Table 2 from several `adqn eval` runs: one table per case suite (paper, vpg, packed), each results.json's
methods on that suite side by side, then the paper's own Table 2.

Separate evaluations combine here when they used the same cases of a suite (scripted baselines with 10 runs
per case, trained models with fewer, say); a suite whose evaluations used different cases is refused.

Usage: python benchmarks/table2.py runs/eval-scripted-10/results.json runs/eval-models/results.json
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from adqn.eval.report import SUITE_TITLES, MethodResult, paper_table2_markdown, read_results, table2_markdown


def read_labelled(path: Path) -> list[MethodResult]:
    """Every suite's methods of one results.json, each labelled with its runs per case."""
    try:
        results = read_results(path)
    except FileNotFoundError as err:
        raise SystemExit(str(err)) from err
    # One pass is one run of every case, so the passes are the runs per case.
    labelled = []
    for r in results:
        label = f"{r.metrics.method} ({len(r.hourly_by_run)} runs/case)"
        labelled.append(replace(r, metrics=replace(r.metrics, method=label)))
    return labelled


def suite_tables(results: list[MethodResult]) -> str:
    """One Table 2 per suite, in the order the suites first appear.

    Raises:
        SystemExit: if the evaluations of one suite used different cases.
    """
    sections = []
    for suite in dict.fromkeys(r.suite for r in results):
        mine = [r for r in results if r.suite == suite]
        totals = {r.metrics.objects_total for r in mine}
        if len(totals) > 1:
            raise SystemExit(
                f"the {suite} evaluations used different cases ({sorted(totals)} objects): not comparable"
            )
        title = SUITE_TITLES.get(suite, suite)
        sections.append(f"## {title}\n\n{table2_markdown(mine, paper_column=suite == 'paper')}")
    return "\n".join(sections)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("results", nargs="+", type=Path, help="results.json files written by adqn eval")
    args = parser.parse_args()
    results = [r for path in args.results for r in read_labelled(path)]
    if not results:
        raise SystemExit("none of these files holds results")
    print(suite_tables(results))
    print("The paper's own Table 2 (V-REP, UR5):\n")
    print(paper_table2_markdown())


if __name__ == "__main__":
    main()
