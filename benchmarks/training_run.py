"""Is a training run learning? Per block of actions: grasp success with and without exploration, and how
well the Q value of an executed grasp ranks its success (AUC; 0.5 = no better than chance).

Reads only the runs' log.jsonl, so it works on a run that is still going. With --plot, draws the
rolling grasp success of every run (all grasps and greedy grasps only) into one PNG.

Usage: python benchmarks/training_run.py runs/adqn-cpu [NAME=runs/other ...] [--block 250] [--plot curve.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from adqn.rl.curve import LearningBlock, learning_blocks, plot_training_curves, read_log
from adqn.rl.q_scale import plot_q_scale


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.0f} %"


def _num(value: float | None, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def markdown(name: str, blocks: list[LearningBlock]) -> str:
    """One run's blocks as a markdown table."""
    lines = [
        f"**{name}**",
        "",
        "| actions | grasps | success (all) | greedy grasps | success (greedy) | shifts | rewarded shifts "
        "| packed scenes | Q AUC | mean Q | epsilon |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for b in blocks:
        greedy = "–" if b.greedy_grasps is None else str(b.greedy_grasps)
        lines.append(
            f"| {b.first}-{b.last} | {b.grasps} | {_pct(b.grasp_success)} | {greedy} "
            f"| {_pct(b.greedy_success)} | {b.shifts} | {b.rewarded_shifts} | {_pct(b.packed)} "
            f"| {_num(b.q_auc)} | {_num(b.mean_q)} "
            f"| {b.epsilon:.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("runs", nargs="+", help="run folders, optionally NAME=FOLDER")
    parser.add_argument("--block", type=int, default=250, help="actions per block")
    parser.add_argument("--plot", type=Path, default=None, help="PNG of the rolling grasp success")
    parser.add_argument(
        "--q-scale", type=Path, default=None, help="PNG of both heads' best-Q histograms over each run"
    )
    args = parser.parse_args()
    logs: dict[str, Path] = {}
    for item in args.runs:
        name, sep, folder = item.partition("=")
        path = Path(folder if sep else name)
        logs[name if sep else path.name] = path / "log.jsonl"
    for name, log in logs.items():
        records = read_log(log)
        if not records:
            parser.error(f"{log} holds no actions: is {log.parent} a training run?")
        print(markdown(name, learning_blocks(records, args.block)))
        print()
    if args.plot is not None:
        plot_training_curves(logs, args.plot)
        print(f"wrote {args.plot}")
    if args.q_scale is not None:
        plot_q_scale({name: read_log(log) for name, log in logs.items()}, args.q_scale)
        print(f"wrote {args.q_scale}")


if __name__ == "__main__":
    main()
