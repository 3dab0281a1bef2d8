"""Reports of a pick-loop run: the JSON document, its markdown summary and the live progress line.

A pick is a grasp whose jaws still held the object over the bin (a drop on the way counts apart);
grasp success = picks / grasp attempts. Picks per hour = picks / total time x 3600, the total taken
three ways (serial, pipelined, physical bound; see :mod:`adqn.pickloop.timeline`). The JSON keeps every
cycle and phase, so any figure in it can be recomputed from its own numbers.

Three clocks, never mixed: ``t_cell`` (the cell timeline: the sum of every phase, its motions and gripper
moves as the cell's clock ran them, simulated in simulation) is what picks per hour are computed on;
``cell_clock`` is how far the cell's own clock advanced; ``wall`` is this machine's elapsed time, which in
simulation includes rendering and physics and says nothing about a real cell's rate.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from adqn.pickloop.figures import figure_paths
from adqn.pickloop.outcome import LoopResult
from adqn.pickloop.timeline import Outcome, PhaseKind, Timeline, Totals

REPORT_VERSION = 1
# What the two pictures beside a report show, as the summary's links name them.
FIGURE_NAMES = ("each cycle's phases on the cell timeline", "picks per hour over cell time")


def _per_hour(count: int | float, seconds: float) -> float:
    return float(count) / seconds * 3600.0 if seconds > 0 else 0.0


def _mode(picks: int, actions: int, seconds: float) -> dict[str, float | None]:
    return {
        "total_s": seconds,
        "seconds_per_action": seconds / actions if actions else None,
        "seconds_per_pick": seconds / picks if picks else None,
        "picks_per_hour": _per_hour(picks, seconds),
        "actions_per_hour": _per_hour(actions, seconds),
    }


def counts(timeline: Timeline) -> dict[str, int]:
    """Cycles, actions, grasps, picks and the other outcomes of a timeline."""
    picks, misses = timeline.count(Outcome.PICKED), timeline.count(Outcome.MISSED)
    drops = timeline.count(Outcome.DROPPED)
    return {
        "cycles": len(timeline.cycles),
        "actions": timeline.actions,
        "grasps": picks + drops + misses,
        "picks": picks,
        "grasp_failures": misses,
        "drops": drops,
        "shifts": timeline.count(Outcome.SHIFTED),
        "no_action_observations": timeline.count(Outcome.NO_ACTION),
        "bad_observations": timeline.count(Outcome.BAD_OBSERVATION),
        "clear_observations": timeline.count(Outcome.CLEAR),
        "rejected_actions": sum(len(cycle.rejections) for cycle in timeline.cycles),
    }


def build_report(result: LoopResult, *, meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """The JSON report of a run.

    Args:
        result: what the loop returned.
        meta: run settings to record (backend, scene, model, command line).

    Returns:
        A JSON-ready dict whose ``picks_per_hour`` is the executed figure (``pipelined``: the end of
        the last phase on the timeline; for a serial run the sum of its phases).
    """
    timeline = result.timeline
    totals = timeline.totals()
    n = counts(timeline)
    picks, actions = n["picks"], n["actions"]
    phase_totals = timeline.phase_totals()
    kinds = {kind.value: 0.0 for kind in PhaseKind}
    for kind, total, _ in phase_totals.values():
        kinds[kind.value] += total
    serial = totals.serial
    report: dict[str, Any] = {
        "report_version": REPORT_VERSION,
        "picks_per_hour": _per_hour(picks, totals.pipelined),
        "actions_per_hour": _per_hour(actions, totals.pipelined),
        "mode": "pipelined" if result.pipelining else "serial",
        "grasp_success": picks / n["grasps"] if n["grasps"] else None,
        "stop_reason": result.stop_reason.value,
        "stop_detail": result.stop_detail,
        "decider": result.decider,
        "cameras": list(result.cameras),
        "meta": meta or {},
        "counts": n,
        "repeated_failures": result.repeated_failures,
        "serial": _mode(picks, actions, serial),
        "pipelined": {**_mode(picks, actions, totals.pipelined), "hidden_s": totals.hidden},
        "bound": {
            **_mode(picks, actions, totals.bound),
            "efficiency_serial": totals.bound / serial if serial > 0 else None,
            "efficiency_pipelined": totals.bound / totals.pipelined if totals.pipelined > 0 else None,
        },
        "phases": {
            name: {"kind": kind.value, "count": count, "total_s": total, "mean_s": total / count}
            for name, (kind, total, count) in phase_totals.items()
        },
        "kinds_s": kinds,
        "total_s": serial,
        "physical_s": kinds[PhaseKind.MOTION.value] + kinds[PhaseKind.GRIPPER.value],
        "cell_clock_s": result.cell_clock_time,
        "wall_time_s": result.wall_time,
        "clock": clock_block(result, simulated=_simulated(meta)),
        "timing_model": _timing_model(result, totals),
        "judge": _judge(result, totals),
        "cycles": [cycle.to_dict() for cycle in timeline.cycles],
    }
    return report


def _simulated(meta: dict[str, Any] | None) -> bool | None:
    backend = (meta or {}).get("backend")
    return None if backend is None else backend == "sim"


def clock_block(result: LoopResult, *, simulated: bool | None) -> dict[str, Any]:
    """Which clock each time of the report is on, and which one picks per hour use.

    Args:
        result: what the loop returned.
        simulated: whether the cell was simulated (None: not recorded).

    Returns:
        ``t_cell_s`` (serial cell timeline, the picks-per-hour basis), ``t_cell_pipelined_s``,
        ``cell_clock_s``, ``wall_s``, ``simulated`` and ``picks_per_hour_basis``.
    """
    totals = result.timeline.totals()
    cell_clock = "the simulated clock (PyBullet steps)" if simulated else "the cell's clock"
    return {
        "picks_per_hour_basis": "t_cell_pipelined_s",
        "t_cell_s": totals.serial,
        "t_cell_pipelined_s": totals.pipelined,
        "cell_clock_s": result.cell_clock_time,
        "wall_s": result.wall_time,
        "simulated": simulated,
        "explanation": f"t_cell is the sum of every phase: motions and gripper moves timed by {cell_clock}, "
        "capture as timing_model.capture says, compute measured; t_cell_pipelined is the end of the last "
        "phase as executed (phases that ran beside the motion overlap it); picks per hour = picks / "
        "t_cell_pipelined x 3600. "
        "wall is this machine's elapsed time for the run"
        + (" (rendering and physics included): not a cell's rate" if simulated else ""),
    }


def _timing_model(result: LoopResult, totals: Totals) -> dict[str, str]:
    per_frame = result.capture_time_per_frame
    rendered = sum(
        phase.wall or 0.0
        for cycle in result.timeline.cycles
        for phase in cycle.phases
        if phase.name == "capture"
    )
    capture = (
        "measured wall time of every capture() call"
        if per_frame is None
        else f"{per_frame * 1000:.1f} ms counted per frame, the time of a real RealSense D435 frame at "
        f"30 fps, not the time it took to render ({rendered:.2f} s of rendering in all, kept as wall_s of "
        "each capture phase)"
    )
    pipelined = (
        "executed: the next observation was captured during each carry once the arm had left every fixed "
        "camera's view (forward kinematics of the carry, widened by the arm's reach, against the hull of "
        "each camera and the workspace box) and decided on in a worker thread while the arm carried and "
        "released; each phase keeps the start it ran at (compute at its measured wall time from the "
        f"capture), and the total is the end of the last phase; {totals.hidden:.2f} s ran beside motion"
        if result.pipelining
        else "serial: every phase one after the other (with --serial, or a camera on the arm), "
        "executed = sum of phases"
    )
    return {
        "motion": "ruckig trajectory durations of the executed motions (the cell's clock ran them)",
        "gripper": "the gripper's reported move times (stroke / speed, plus settling)",
        "compute": "measured wall time on this machine: perception (heightmaps), inference, action checks",
        "verify": "measured wall time of reading the gripper state",
        "capture": capture,
        "clock": "cell_clock_s is how far the cell's clock advanced: in simulation the simulated time, "
        "which must match physical_s (motion + gripper) to within the rounding to 1/240 s physics steps; "
        "on a real cell wall time, whose excess over total_s is overhead no phase accounts for",
        "serial": "the sum of every phase, what the same phases take one after another",
        "pipelined": pipelined,
        "bound": "per pick the time-optimal cycle (adqn.pickloop.bound): ruckig's joint moves from where "
        "the approach started to the grasp and from there to the drop pose at the Rizon 4's full limits "
        "(velocity scale 1), the jaw moves at the 2F-85's full stroke speed, zero capture, compute and "
        "verification; other cycles (misses, shifts, re-observations) count their motions and jaw moves "
        "at full speed",
    }


def _judge(result: LoopResult, totals: Totals) -> dict[str, Any] | None:
    if result.judge is None:
        return None
    binned = result.judge.get("in_bin", 0)
    count = int(binned) if isinstance(binned, (int, float)) else 0
    return {
        **result.judge,
        "source": "simulator facts (object positions); the loop never read them",
        "binned_per_hour_serial": _per_hour(count, totals.serial),
        "binned_per_hour_pipelined": _per_hour(count, totals.pipelined),
    }


def write_report(report: dict[str, Any], path: Path, *, summary_path: Path | None = None) -> Path:
    """Write the JSON report and its markdown summary (beside it with ``.md`` unless given).

    A run with cycles gets its two pictures (:func:`adqn.pickloop.figures.write_figures`, drawn beside
    the JSON) linked from the summary.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2) + "\n")
    md = summary_path or path.with_suffix(".md")
    text = markdown_summary(report)
    if report["cycles"]:  # adqn pick-loop draws both pictures for every run with cycles
        for name, picture in zip(FIGURE_NAMES, figure_paths(path), strict=True):
            text += f"\n![{name}]({Path(os.path.relpath(picture, md.parent)).as_posix()})\n"
    md.write_text(text)
    return path


def _fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def markdown_summary(report: dict[str, Any]) -> str:
    """A readable summary: headline figures, serial vs pipelined vs bound, phase breakdown."""
    n = report["counts"]
    success = report["grasp_success"]
    lines = [
        "# Pick loop report",
        "",
        f"- decider: {report['decider']}; cameras: {', '.join(report['cameras'])}",
        f"- stopped: {report['stop_reason']} ({report['stop_detail']})",
        f"- {n['picks']} picks in {n['grasps']} grasps "
        f"(success {_fmt(None if success is None else 100 * success)} %), "
        f"{n['drops']} dropped on the way, {n['shifts']} shifts, {n['actions']} actions, "
        f"{n['cycles']} observations, {report.get('repeated_failures', 0)} repeated failures "
        "(a 3rd failed grasp in a row at one spot)",
        f"- **picks per hour: {report['picks_per_hour']:.1f}** "
        f"(as executed: {report['mode']}, on the cell timeline)",
        f"- {time_line(report)}",
    ]
    judge = report.get("judge")
    if judge:
        lines.append(
            f"- judge (simulator facts): {judge['in_bin']} of {judge['objects']} objects in the bin, "
            f"{judge['in_workspace']} left in the workspace, {judge['lost']} lost; "
            f"{judge['binned_per_hour_serial']:.1f} binned per hour (serial)"
        )
    lines += [
        "",
        "| timeline | total s | s / action | s / pick | picks / h | actions / h | bound / this |",
        "|---|---|---|---|---|---|---|",
    ]
    efficiency = {"serial": "efficiency_serial", "pipelined": "efficiency_pipelined"}
    for mode in ("serial", "pipelined", "bound"):
        m = report[mode]
        ratio = report["bound"].get(efficiency[mode]) if mode in efficiency else 1.0
        cells = [
            mode,
            _fmt(m["total_s"]),
            _fmt(m["seconds_per_action"], 2),
            _fmt(m["seconds_per_pick"], 2),
            _fmt(m["picks_per_hour"]),
            _fmt(m["actions_per_hour"]),
            f"{_fmt(None if ratio is None else 100 * ratio)} %",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    total = report["total_s"]
    lines += ["", "| phase | kind | count | total s | mean s | share |", "|---|---|---|---|---|---|"]
    for name, ph in report["phases"].items():
        share = 100 * ph["total_s"] / total if total > 0 else 0.0
        cells = [
            name,
            ph["kind"],
            str(ph["count"]),
            f"{ph['total_s']:.3f}",
            f"{ph['mean_s']:.3f}",
            f"{share:.1f} %",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "How the times were taken:", ""]
    lines += [f"- {key}: {text}" for key, text in report["timing_model"].items()]
    return "\n".join(lines) + "\n"


def time_line(report: dict[str, Any]) -> str:
    """The report's clocks in one labelled sentence (cell timeline, cell clock, wall)."""
    clock = report["clock"]
    cell = "sim clock" if clock["simulated"] else "cell clock"
    return (
        f"t_cell {clock['t_cell_s']:.1f} s (cell timeline: picks per hour are computed on it; "
        f"{report['physical_s']:.1f} s of it motion and gripper, {clock['cell_clock_s']:.1f} s on the "
        f"{cell}) | wall {clock['wall_s']:.1f} s (this machine"
        + (", rendering and physics included)" if clock["simulated"] else ")")
    )


def progress_line(timeline: Timeline, *, wall: float | None = None) -> str:
    """One line of live progress: picks, grasp success, picks per hour on the cell timeline, clocks.

    Args:
        timeline: the cycles so far.
        wall: wall-clock seconds since the run started (omitted when None).
    """
    n = counts(timeline)
    totals = timeline.totals()
    success = f"{100 * n['picks'] / n['grasps']:.0f} %" if n["grasps"] else "-"
    serial = _per_hour(n["picks"], totals.serial)
    pipelined = _per_hour(n["picks"], totals.pipelined)
    clocks = f"t_cell {totals.serial:7.1f} s (cell timeline)"
    if wall is not None:
        clocks += f" | wall {wall:6.1f} s"
    return (
        f"cycle {n['cycles']:3d} | actions {n['actions']:3d} | "
        f"picks {n['picks']:3d}/{n['grasps']} ({success}) | "
        f"{serial:6.1f} picks/h serial, {pipelined:6.1f} pipelined (on t_cell) | {clocks}"
    )
