"""Held-out learning curve: a training run's snapshots evaluated on a case suite, against actions.

The training log's rolling success mixes exploration, the training scenes and a moving network; this
asks the question that matters - how well does the network of action N clear scenes it never saw? Name
each evaluated snapshot FAMILY@ACTIONS in `adqn eval` (the untrained network is @0):

    adqn eval --model adqn@0=runs/adqn-untrained \
        --model adqn@500=runs/adqn-cpu/checkpoints/actions-000500.pt ... --runs 1 --out runs/eval-snapshots

Choosing a checkpoint reads the validation cases (training-split objects, other seeds), never a test
suite: `adqn eval --cases adqn/eval/validation_cases ...` (its results are filed under the paper suite).

Usage: python benchmarks/heldout_curve.py runs/eval-snapshots/results.json [...] [--suite packed]
       [--plot curve.png]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

from adqn.eval.cases import Suite
from adqn.eval.report import MethodResult, read_results


@dataclass(frozen=True)
class CurvePoint:
    """One snapshot's result on the paper's test cases."""

    family: str
    actions: int
    result: MethodResult


def snapshot_name(name: str) -> tuple[str, int] | None:
    """(family, actions) of a method named FAMILY@ACTIONS, None for any other name."""
    family, sep, actions = name.rpartition("@")
    if not sep or not family or not actions.isdigit():
        return None
    return family, int(actions)


def read_points(paths: list[Path], suite: Suite = "paper") -> list[CurvePoint]:
    """Every FAMILY@ACTIONS method on ``suite`` in these results.json files."""
    points = []
    for path in paths:
        try:
            results = [r for r in read_results(path) if r.suite == suite]
        except FileNotFoundError as err:
            raise SystemExit(str(err)) from err
        for result in results:
            parsed = snapshot_name(result.metrics.method)
            if parsed is not None:
                points.append(CurvePoint(*parsed, result))
    return sorted(points, key=lambda p: (p.family, p.actions))


def markdown(points: list[CurvePoint]) -> str:
    """The curve as a table: one row per snapshot."""
    lines = [
        "| run | actions trained | runs/case | objects picked | success rate | completion "
        "| grasp efficiency | shifts / action | shifts that changed the scene | picks / h |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in points:
        m = p.result.metrics
        spread = f" ± {100 * p.result.success_std:.1f}" if len(p.result.success_by_run) > 1 else ""
        lines.append(
            f"| {p.family} | {p.actions} | {len(p.result.hourly_by_run)} "
            f"| {m.objects_picked_per_runset:.1f} / {m.objects_total} | {100 * m.success_rate:.1f}{spread} % "
            f"| {100 * m.vpg_completion:.1f} % | {100 * m.grasp_efficiency:.1f} % "
            f"| {m.shifts_per_action:.2f} | {100 * m.shifts_changed_scene:.0f} % | {m.picks_per_hour:.0f} |"
        )
    return "\n".join(lines)


def cases_label(paths: list[Path], suite: Suite) -> str:
    """What the results were run on, for the plot: the ``--cases`` folder's name where every file names
    the same one (validation cases are filed under the paper suite), else the suite."""
    folders = set()
    for path in paths:
        arguments = json.loads(path.read_text()).get("arguments", {})
        folders.add(str(arguments.get("cases", "None")))
    if len(folders) == 1 and (folder := folders.pop()) != "None":
        return Path(folder).name.replace("_", " ")
    return f"{suite} cases"


def plot(points: list[CurvePoint], out: Path, cases: str = "paper cases") -> None:
    """Success rate, grasp efficiency and shift use of each family's snapshots against actions trained."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharex=True)
    for family in sorted({p.family for p in points}):
        mine = [p for p in points if p.family == family]
        actions = [p.actions for p in mine]
        success = [100 * p.result.metrics.success_rate for p in mine]
        spread = [100 * p.result.success_std for p in mine]
        axes[0].errorbar(actions, success, yerr=spread, marker="o", capsize=3, label=family)
        efficiency = [100 * p.result.metrics.grasp_efficiency for p in mine]
        axes[1].plot(actions, efficiency, marker="o", label=family)
        shifts = [100 * p.result.metrics.shifts_per_action for p in mine]
        axes[2].plot(actions, shifts, marker="o", label=family)
    axes[0].set_title(f"objects picked ({cases})")
    axes[1].set_title("grasp efficiency (picks / actions)")
    axes[2].set_title("shift use (shifts / actions)")
    for axis in axes:
        axis.set_xlabel("training actions")
        axis.set_ylabel("%")
        axis.grid(alpha=0.3)
        axis.legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("results", nargs="+", type=Path, help="results.json files written by adqn eval")
    parser.add_argument("--plot", type=Path, default=None, help="write the curve to this PNG")
    parser.add_argument(
        "--suite",
        choices=["paper", "vpg", "packed"],
        default="paper",
        help="the suite whose results to read (validation cases run with --cases are filed as paper)",
    )
    args = parser.parse_args()
    points = read_points(args.results, args.suite)
    if not points:
        raise SystemExit(f"no method named FAMILY@ACTIONS on the {args.suite} suite in these files")
    print(markdown(points))
    if args.plot is not None:
        plot(points, args.plot, cases_label(args.results, args.suite))
        print(f"\ncurve: {args.plot}")


if __name__ == "__main__":
    main()
