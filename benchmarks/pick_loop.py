"""Picks per hour of the pick loop over several 10-object test scenes: serial and pipelined, executed.

Runs `adqn pick-loop` four times per seed for each decider (the scripted heuristic, an ONNX model, ...):
as before (`--serial`), with the fast cell's motion (`--serial --blend`), pipelined (`--blend`) and
pipelined with the jaws opened to the object (`--blend --jaw-clearance 10`), one right after the other
so all see the same machine load, and prints one table per decider and mode plus the phase breakdown
per action. Motion is simulated at the cell's
configured limits; compute is measured here, so run the deciders in the same invocation to compare them.
With --reports it only summarises reports an earlier run wrote.

Usage:
    python benchmarks/pick_loop.py --decider heuristic --decider models/adqn.onnx --seeds 0 1 2 --out runs/pl
    python benchmarks/pick_loop.py --decider http://127.0.0.1:8765 --seeds 0 1 --out runs/pl  # adqn serve
    python benchmarks/pick_loop.py --reports runs/pl/adqn
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from adqn.cli.main import main as adqn

COLUMNS = (
    "| seed | picks / grasps | in bin (simulator) | actions | sum of phases s | picks/h on it | executed s "
    "| picks/h executed | bound s | picks/h bound |"
)


# before: the loop as it was (one step after another, every via point at rest); serial: the fast cell's
# motion without pipelining; pipelined: both; fitted: pipelined, each grasp opened only as wide as the
# heightmap shows the object between the fingers, 10 mm beside each pad.
MODES = {
    "before": ["--serial"],
    "serial": ["--serial", "--blend"],
    "pipelined": ["--blend"],
    "fitted": ["--blend", "--jaw-clearance", "10"],
}


def run_decider(decider: str, seeds: list[int], objects: int, out: Path) -> dict[str, list[Path]]:
    """Per seed, a run in each of :data:`MODES` one after the other (so all see the same load); returns
    the report paths per mode."""
    if decider in ("heuristic", "random"):
        who = ["--agent", decider]
    elif decider.startswith(("http://", "https://")):
        who = ["--server", decider]  # the grasp server a cell controller asks over REST
    else:
        who = ["--model", decider]
    reports: dict[str, list[Path]] = {mode: [] for mode in MODES}
    for seed in seeds:
        for mode, flags in MODES.items():
            report = out / mode / f"seed{seed}.json"
            argv = [
                "pick-loop",
                *who,
                *flags,
                "--objects",
                str(objects),
                "--seed",
                str(seed),
                "--report",
                str(report),
            ]
            code = adqn([*argv, "--quiet"])
            if code not in (0, 1):  # 1: a fault ended the run; its report is still written and counted
                raise SystemExit(f"pick-loop {' '.join(argv)} failed with exit status {code}")
            reports[mode].append(report)
    return reports


def _per_hour(count: int, seconds: float) -> float:
    return 3600.0 * count / seconds if seconds > 0 else 0.0


def summarise(name: str, reports: list[Path]) -> str:
    """The markdown table of one decider's runs and its phase breakdown per action."""
    rows, data = (
        [COLUMNS, "|---|---|---|---|---|---|---|---|---|---|"],
        [json.loads(p.read_text()) for p in reports],
    )
    total: dict[str, Any] = {"picks": 0, "grasps": 0, "binned": 0, "objects": 0, "actions": 0, "lost": 0}
    times = {"serial": 0.0, "pipelined": 0.0, "bound": 0.0}
    phases: dict[str, float] = {}
    physical = 0.0  # motion and jaw time as executed (the jaws' opening during the carry counted once)
    opened_moving = 0.0  # the jaws' moves during arm motions (the release's start, the pre-shaping)
    for path, report in zip(reports, data, strict=True):
        overlap = sum(p.get("overlap_s", 0.0) for c in report["cycles"] for p in c["phases"])
        physical += report["physical_s"] - overlap
        opened_moving += overlap
        n, judge = report["counts"], report.get("judge") or {}
        seconds = {mode: report[mode]["total_s"] for mode in times}
        rows.append(
            f"| {path.stem.removeprefix('seed')} | {n['picks']}/{n['grasps']} | "
            f"{judge.get('in_bin', '-')}/{judge.get('objects', '-')} ({judge.get('lost', '-')} lost) | "
            f"{n['actions']} | "
            + " | ".join(f"{seconds[m]:.1f} | {_per_hour(n['picks'], seconds[m]):.0f}" for m in times)
            + " |"
        )
        for key, value in (("picks", n["picks"]), ("grasps", n["grasps"]), ("actions", n["actions"])):
            total[key] += value
        total["binned"] += int(judge.get("in_bin", 0))
        total["objects"] += int(judge.get("objects", 0))
        total["lost"] += int(judge.get("lost", 0))
        for mode in times:
            times[mode] += seconds[mode]
        for phase, values in report["phases"].items():
            phases[phase] = phases.get(phase, 0.0) + values["total_s"]
    success = f"{100 * total['picks'] / total['grasps']:.0f} %" if total["grasps"] else "-"
    rows.append(
        f"| all | {total['picks']}/{total['grasps']} ({success}) | {total['binned']}/{total['objects']} "
        f"({total['lost']} lost) | "
        f"{total['actions']} | "
        + " | ".join(f"{times[m]:.1f} | **{_per_hour(total['picks'], times[m]):.0f}**" for m in times)
        + " |"
    )
    actions = max(total["actions"], 1)
    breakdown = ", ".join(
        f"{phase} {seconds / actions:.2f}" for phase, seconds in sorted(phases.items(), key=lambda kv: -kv[1])
    )
    share = {m: times["bound"] / times[m] if times[m] > 0 else 0.0 for m in ("serial", "pipelined")}
    # What ran beside the motion minus the arm's wait for a late decision (a wait is on the timeline).
    hidden = times["serial"] - times["pipelined"] - opened_moving - phases.get("wait", 0.0)
    compute = sum(phases.get(name, 0.0) for name in ("capture", "perception", "inference", "check"))
    return "\n".join(
        [
            f"**{name}** ({data[0]['decider'] if data else '-'})",
            "",
            *rows,
            "",
            f"Bound / executed {100 * share['pipelined']:.0f} %. Jaws moving during arm motions "
            f"{opened_moving:.1f} s. Hidden behind motion "
            f"{hidden:.1f} s of {compute:.1f} s capture and compute "
            f"({100 * hidden / compute if compute > 0 else 0:.0f} %). "
            f"Motion and jaws as executed {physical:.1f} s ({physical / max(total['picks'], 1):.2f} s "
            f"per pick: {_per_hour(total['picks'], physical):.0f} picks/h with compute fully hidden). "
            f"Per action (sum of phases, {times['serial'] / actions:.2f} s): {breakdown}.",
        ]
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--decider", action="append", default=[], help="heuristic, random, an .onnx model or a server's URL"
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="scene seeds")
    parser.add_argument("--objects", type=int, default=10, help="objects per scene")
    parser.add_argument("--out", type=Path, default=Path("runs/pick-loop-benchmark"), help="report folder")
    parser.add_argument("--reports", type=Path, nargs="*", default=[], help="only summarise these folders")
    args = parser.parse_args()
    if not args.decider and not args.reports:
        parser.error("give --decider (repeatable) to run, or --reports to summarise earlier runs")
    folders = {folder.name: sorted(folder.glob("seed*.json")) for folder in args.reports}
    for decider in args.decider:
        name = "server" if decider.startswith(("http://", "https://")) else Path(decider).stem
        for mode, paths in run_decider(decider, args.seeds, args.objects, args.out / name).items():
            folders[f"{name} {mode}"] = paths
    for name, reports in folders.items():
        if not reports:
            parser.error(f"no seed*.json reports for {name}")
        print(summarise(name, reports))
        print()


if __name__ == "__main__":
    main()
