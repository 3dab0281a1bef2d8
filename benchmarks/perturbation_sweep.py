"""Robustness to a real cell's errors: one model's success as the simulated cell drifts from what it
believes (``adqn eval --perturb``, :mod:`adqn.sim.perturb`).

Levels: none (the baseline, run in the same sweep); calibration error 1 mm / 0.5 deg, 3 mm / 1 deg and
5 mm / 2 deg (paired), 3 mm and 1 deg apart; depth noise 2x and 3x the D435 model (and 2x noise with 2x
holes); both cameras tilted a further 15 and 30 deg from vertical about their aim point. Every level runs
``adqn eval`` once per suite, with the same cases and seeds (so the same scenes, noise draws and error
directions per run), and the table gives each level's success rate (objects picked / objects to pick),
grasp efficiency (picks / actions) and the success rate's drop from the baseline, in points.

``--leveling both`` runs every level without and with ``adqn eval --level-table`` (each view leveled on its
table before fusion, :mod:`adqn.perception.leveling`), paired level by level; drops are always against the
baseline without leveling (so a sweep refuses ``--leveling on`` alone). ``--heightmaps`` shows how each
level (and leveling) changes the fused heightmaps of one case, ``--corrections`` the corrections leveling
makes on the first observation of every ``--quick`` case.

Run: ``python benchmarks/perturbation_sweep.py --out runs/perturbation-sweep [--full] [--runs 1]
[--leveling off|on|both]`` (``--quick`` subsets of each suite unless ``--full``; not part of the test
suite). Writes ``sweep.md`` and ``sweep.json`` under ``--out``, and each level's own ``adqn eval`` report
beside them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from statistics import median
from typing import Any

LEVELS: dict[str, tuple[str, ...]] = {
    "none": (),
    "1 mm / 0.5 deg": ("camera_mm=1", "camera_deg=0.5"),
    "3 mm / 1 deg": ("camera_mm=3", "camera_deg=1"),
    "5 mm / 2 deg": ("camera_mm=5", "camera_deg=2"),
    "3 mm": ("camera_mm=3",),
    "1 deg": ("camera_deg=1",),
    "noise 2x": ("depth_noise=2",),
    "noise 3x": ("depth_noise=3",),
    "noise 2x, holes 2x": ("depth_noise=2", "depth_holes=2"),
    "tilt 15 deg": ("tilt_deg=15",),
    "tilt 30 deg": ("tilt_deg=30",),
}
GOAL_LEVELS = ("3 mm / 1 deg", "noise 2x")
GOAL_POINTS = 3.0
LEVELING = {"off": (False,), "on": (True,), "both": (False, True)}


def main() -> int:
    """Run every level on every suite, then write the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", default="models/adqn.onnx", help="the model under test")
    parser.add_argument("--out", type=Path, required=True, help="folder for the sweep")
    parser.add_argument("--suites", nargs="+", default=["paper", "packed"], help="suites to run")
    parser.add_argument("--levels", nargs="+", default=list(LEVELS), choices=list(LEVELS), metavar="LEVEL")
    parser.add_argument("--runs", type=int, default=1, help="runs per case (with --full)")
    parser.add_argument("--full", action="store_true", help="every case of each suite, not --quick")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument(
        "--corrections",
        action="store_true",
        help="instead: the corrections leveling makes at each level, on the first observation of every "
        "--quick case of the suites (no runs)",
    )
    parser.add_argument(
        "--leveling",
        choices=list(LEVELING),
        default="off",
        help="run levels with each view leveled on its table (adqn eval --level-table): off, on, or both",
    )
    parser.add_argument(
        "--heightmaps",
        action="store_true",
        help="instead: how each level changes the fused heightmaps of case-00-clutter (no runs)",
    )
    args = parser.parse_args()
    if args.heightmaps:
        print(heightmap_table(args.levels, leveled=LEVELING[args.leveling]))
        return 0
    if args.corrections:
        print(correction_table(args.levels, args.suites))
        return 0
    if "none" not in args.levels or args.leveling == "on":
        parser.error(
            "--levels must include none and --leveling off or both: drops are measured against the "
            "unleveled baseline in the same sweep"
        )
    rows: list[Row] = []
    for level in args.levels:  # every suite at a level before the next: a cut-short sweep stays paired
        for suite in args.suites:
            for leveled in LEVELING[args.leveling]:
                rows.append(run_level(args, suite, level, leveled=leveled))
                write_table(rows, args.out)
    print((args.out / "sweep.md").read_text())
    return 0


@dataclass
class Row:
    """One level on one suite, as its results.json reports it."""

    suite: str
    level: str
    perturb: str
    recorded: str  # what adqn eval wrote into results.json
    runs: int
    objects: int
    picked: float
    success: float  # %
    grasp_efficiency: float  # % of actions that picked
    actions: int
    lost: int
    wall_s: float
    leveled: bool = False
    drop_points: float = 0.0


def heightmap_table(
    levels: list[str], case_name: str = "case-00-clutter", *, leveled: tuple[bool, ...] = (False,)
) -> str:
    """Per level (and leveling), the first observation of one case against the unperturbed, unleveled
    one (same seed): mean height change and the cells the agent's 10 mm threshold calls objects."""
    from adqn.eval.cases import load_cases
    from adqn.perception.grid import HeightmapSpec
    from adqn.sim.env import SimEnv
    from adqn.sim.perturb import parse_perturbations
    from hardware.config import CellConfig

    cell = CellConfig()
    spec = HeightmapSpec.from_workspace(cell.workspace)
    case = load_cases(names=[case_name])[0]
    rows = [
        f"| Level ({case_name}, seed 0) | Leveled | mean abs height change (mm) | cells over 10 mm "
        "| IoU with none |"
    ]
    rows.append("|---|---|---:|---:|---:|")
    base = None
    for level in levels:
        for level_table in leveled:
            perturbation = parse_perturbations(LEVELS[level])
            env = SimEnv(cell, spec, split="test", seed=0, perturbation=perturbation, level_table=level_table)
            env.reset(scene=case.scene)
            heights = env.observe().depth
            env.close()
            base = heights if base is None else base
            tall, tall0 = heights > 0.01, base > 0.01
            change = 1000.0 * float(abs(heights - base).mean())
            iou = (tall & tall0).sum() / (tall | tall0).sum()
            on = "yes" if level_table else "no"
            rows.append(f"| {level} | {on} | {change:.2f} | {int(tall.sum())} | {iou:.2f} |")
    return "\n".join(rows)


def correction_table(levels: list[str], suites: list[str]) -> str:
    """Per level, what leveling does to the views of the first observation of each --quick case (seed
    0): how many it corrected, and the rotation and height change it applied (median and largest)."""
    from adqn.perception.grid import HeightmapSpec
    from adqn.sim.env import SimEnv
    from adqn.sim.perturb import parse_perturbations
    from hardware.config import CellConfig

    cell = CellConfig()
    spec = HeightmapSpec.from_workspace(cell.workspace)
    cases = [case for suite in suites for case in _quick_cases(suite)]
    rows = [
        f"| Level ({len(cases)} cases, seed 0) | Views corrected | Tilt (deg): median, max "
        "| Height (mm): median abs, max abs |",
        "|---|---:|---:|---:|",
    ]
    for level in levels:
        views = []
        for case in cases:
            perturbation = parse_perturbations(LEVELS[level])
            env = SimEnv(cell, spec, split="test", seed=0, perturbation=perturbation, level_table=True)
            env.reset(scene=case.scene)
            env.capture()
            env.close()
            views += env.last_leveling
        applied = [v for v in views if v.applied]
        tilt = [v.tilt_deg or 0.0 for v in applied]
        height = [abs(v.height_mm or 0.0) for v in applied]
        tilts = f"{median(tilt or [0]):.3f}, {max(tilt, default=0):.3f}"
        heights = f"{median(height or [0]):.2f}, {max(height, default=0):.2f}"
        rows.append(f"| {level} | {len(applied)} / {len(views)} | {tilts} | {heights} |")
    return "\n".join(rows)


def _quick_cases(suite: str) -> list[Any]:
    """The cases ``adqn eval --quick`` runs for ``suite`` (paper or packed)."""
    from adqn.eval.cases import CASES_DIR, PACKED_CASES_DIR, QUICK_CASES, load_cases

    if suite == "paper":
        return load_cases(CASES_DIR, names=QUICK_CASES)
    if suite == "packed":
        return load_cases(PACKED_CASES_DIR)[:4]
    raise SystemExit(f"--corrections runs the paper and packed suites, not {suite!r}")


def run_level(args: argparse.Namespace, suite: str, level: str, *, leveled: bool = False) -> Row:
    """One ``adqn eval`` at one level on one suite (``leveled``: with --level-table); its figures from
    results.json."""
    name = level.replace(" ", "").replace("/", "-").replace(",", "_") + ("-leveled" if leveled else "")
    out = args.out / suite / name
    command = [sys.executable, "-m", "adqn.cli.main", "eval", "--model", f"adqn={args.model}"]
    command += ["--suite", suite, "--out", str(out), "--workers", str(args.workers), "--seed", "0"]
    command += ["--timing-repeats", "0", "--strip-cases", "0", "--no-progress"]
    command += ["--runs", str(args.runs)] if args.full else ["--quick"]
    for item in LEVELS[level]:
        command += ["--perturb", item]
    command += ["--level-table"] if leveled else []
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    document = json.loads((out / "results.json").read_text())
    result = document["results"][0]
    return Row(
        suite=suite,
        level=level,
        perturb=" ".join(LEVELS[level]) or "none",
        recorded=document["perturbation"],
        runs=result["runs"],
        objects=result["objects_total"],
        picked=result["objects_picked_per_runset"],
        success=100.0 * result["success_rate"],
        grasp_efficiency=100.0 * result["grasp_efficiency"],
        actions=result["actions"],
        lost=result["objects_lost"],
        wall_s=wall,
        leveled=bool(document["config"].get("level_table", False)),
    )


def write_table(rows: list[Row], out: Path) -> None:
    """sweep.json and sweep.md: per suite, each level against that suite's baseline."""
    out.mkdir(parents=True, exist_ok=True)
    baseline = {r.suite: r.success for r in rows if r.level == "none" and not r.leveled}
    lines = [
        "| Suite | Level (`--perturb`) | Leveled | Runs | Objects picked | Success (%) | Drop (points) "
        "| Grasp eff. (%) | Actions | Lost | Wall (s) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    suites = list(dict.fromkeys(r.suite for r in rows))
    for r in sorted(rows, key=lambda r: suites.index(r.suite)):
        r.drop_points = baseline[r.suite] - r.success
        lines.append(
            f"| {r.suite} | {r.level} (`{r.perturb}`) | {'yes' if r.leveled else 'no'} | {r.runs} "
            f"| {r.picked:g} / {r.objects} "
            f"| {r.success:.1f} | {r.drop_points:+.1f} | {r.grasp_efficiency:.1f} | {r.actions} "
            f"| {r.lost} | {r.wall_s:.0f} |"
        )
    lines += ["", *_goal_lines(rows)]
    (out / "sweep.md").write_text("\n".join(lines) + "\n")
    (out / "sweep.json").write_text(json.dumps([asdict(r) for r in rows], indent=2) + "\n")


def _goal_lines(rows: list[Row]) -> list[str]:
    """Whether the issue's goal (at most 3 points lost at 3 mm / 1 deg and at 2x noise) is met."""
    return [
        f"- {r.suite}, {r.level}{', leveled' if r.leveled else ''}: drop {r.drop_points:+.1f} points, "
        + ("met" if r.drop_points <= GOAL_POINTS else "missed")
        for r in rows
        if r.level in GOAL_LEVELS
    ]  # in the order run


if __name__ == "__main__":
    raise SystemExit(main())
