"""`adqn pick-loop`: run the cell controller loop and measure picks per hour.

Builds the cell (the PyBullet cell with a scene, or the real cell from its YAML), the agent (the shipped
ADQN model by default, a scripted agent, an ONNX model in process, or the grasp server over REST), runs
:class:`~adqn.pickloop.PickLoop` and writes the report with its two pictures beside it. Picks per hour are
computed on the cell timeline (``t_cell``), never on wall time. Exit status: 0 when the run ended normally
(workspace clear or a limit reached), 1 when a fault stopped it (the report is still written), 130 when
interrupted.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from adqn import SHIPPED_MODEL
from adqn.cli.main import UserError
from adqn.cli.pick_loop_options import (
    add_agent_arguments,
    add_cell_arguments,
    add_output_arguments,
    add_stop_arguments,
)

if TYPE_CHECKING:
    from adqn.agents import Agent

logger = logging.getLogger(__name__)

FAULTS = (
    "server_unavailable",
    "server_refused",
    "model_changed",
    "hardware_fault",
    "motion_refused",
    "no_observation",
)


def register(subparsers: Any) -> None:
    """Add the ``pick-loop`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "pick-loop",
        help="run the pick loop on the simulated or real cell and measure picks per hour",
        description="Observe, decide, check, execute, verify, repeat until the workspace is clear or a limit "
        "is reached. Reports picks per hour from a timeline of every phase: serial, pipelined (capture and "
        "inference hidden behind motion) and the arm's physical bound.",
    )
    add_cell_arguments(parser)
    add_agent_arguments(parser)
    add_stop_arguments(parser)
    add_output_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build the cell and agent, run the loop, print and write the report."""
    from adqn.pickloop import PickLoop
    from adqn.pickloop.figures import write_figures
    from adqn.pickloop.loop import D435_FRAME_TIME
    from adqn.pickloop.record import SimJudge
    from adqn.pickloop.report import build_report, progress_line, write_report
    from adqn.recording.live import RunRecorder, open_recording

    _validate(args)
    agent = _agent(args)
    logger.info("pick-loop: agent %s", agent.name)
    env = cell = None
    recorder: RunRecorder | None = None
    try:
        if args.backend == "sim":
            env = _sim_env(args, agent.spec)
            cell, judge = _behind_safety(env.cell), SimJudge(env)
            default_capture: float | None = D435_FRAME_TIME
        else:
            cell, judge, default_capture = _real_cell(args), None, None
            cell.connect()
        cameras = _cameras(args, cell.config)
        config = _loop_config(args, cameras, default_capture)
        show = _progress(progress_line, quiet=args.quiet)
        if args.record is not None:  # the cycle folders, and run.rrd where rerun-sdk is installed
            recorder, cell = open_recording(args.record, cell, name=f"pick-loop {agent.name}")
        loop = PickLoop(cell, agent, config, judge=judge, recorder=recorder, on_cycle=show)
        result = loop.run()
    finally:
        if recorder is not None:
            recorder.close()
        if not args.quiet and sys.stderr.isatty():
            print(file=sys.stderr)
        if env is not None:
            env.close()
        elif cell is not None:
            cell.disconnect()
        _release(agent)
    report = build_report(result, meta=_meta(args, env))
    if args.report is not None:
        write_report(report, args.report, summary_path=args.summary)
        if result.timeline.cycles:
            pictures = write_figures(result.timeline, args.report, title=result.decider)
            logger.info("pick-loop: figures %s and %s", pictures.timeline, pictures.rate)
    _print_result(report, args.report, args.summary)
    if result.stop_reason.value == "interrupted":
        return 130
    return 1 if result.stop_reason.value in FAULTS else 0


def _loop_config(args: argparse.Namespace, cameras: tuple[str, ...], default_capture: float | None) -> Any:
    """The loop's settings from the command line (capture time: the camera's own where not given)."""
    from adqn.pickloop import LoopConfig

    return LoopConfig(
        cameras=cameras,
        top_k=args.top_k,
        max_picks=args.picks,
        max_duration=args.duration,
        max_actions=args.max_actions,
        capture_time_per_frame=default_capture if args.capture_time is None else args.capture_time,
        min_coverage=args.min_coverage,
        pipeline=not args.serial,
        blend=args.blend,
        level_table=args.level_table,
        jaw_clearance=args.jaw_clearance,
    )


def _validate(args: argparse.Namespace) -> None:
    if args.backend == "real" and args.cell is None:
        raise UserError("--backend real needs --cell CELL.yaml (with a `real:` section naming the devices)")
    if args.backend == "real" and args.scene is not None:
        raise UserError("--scene is for the simulated cell; a real cell's scene is what lies on its table")
    for name in ("picks", "max_actions", "objects"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise UserError(f"--{name.replace('_', '-')} must be at least 1, got {value}")
    if args.api_key is not None and args.server is None:
        raise UserError("--api-key is only used with --server")


def _agent(args: argparse.Namespace) -> Agent:
    """The agent --agent, --model or --server names; the shipped model (or the heuristic) when none does."""
    from adqn.agents import AgentSpec, ServerOptions, make_agent
    from adqn.client import ServerUnavailableError

    _default_agent(args)
    primitives = tuple(p.strip() for p in args.primitives.split(",") if p.strip())
    if args.model is not None:
        spec = AgentSpec.parse(str(args.model), primitives=primitives)
    elif args.server is not None:
        spec = AgentSpec.parse(args.server, primitives=primitives)
        if spec.kind != "server":
            raise UserError(f"--server {args.server!r}: give the server's URL, e.g. http://127.0.0.1:8000")
    else:
        spec = AgentSpec.parse(args.agent)
    options = ServerOptions(
        api_key=args.api_key, timeout=args.timeout, retries=args.retries, backoff=args.backoff
    )
    try:
        agent = make_agent(spec, seed=args.seed, threads=args.threads, server=options)
    except ServerUnavailableError as err:
        raise UserError(f"cannot reach the grasp server: {err}") from err
    if spec.kind == "model":
        card = Path(args.model).with_suffix(".json").name
        logger.info("pick-loop: model %s (%s, card %s), run in process", args.model, agent.name, card)
    elif spec.kind != "server":
        logger.info("pick-loop: scripted %s agent (not a learned policy)", args.agent)
    return agent


def _default_agent(args: argparse.Namespace) -> None:
    """With no agent named: the shipped ADQN model, or the heuristic (with a warning) when it is missing."""
    from adqn.agents import model_available

    if args.model is not None or args.agent is not None or args.server is not None:
        return
    if model_available(SHIPPED_MODEL):
        args.model = SHIPPED_MODEL
        logger.info("pick-loop: no agent named: running the shipped ADQN model %s", SHIPPED_MODEL)
        return
    args.agent = "heuristic"
    logger.warning(
        "pick-loop: no shipped model at %s (or its card %s): running the scripted HEURISTIC "
        "agent, not a learned policy; name one with --model or --agent",
        SHIPPED_MODEL,
        SHIPPED_MODEL.with_suffix(".json").name,
    )


def _release(agent: Agent) -> None:
    """Close what the agent holds open (a server connection)."""
    from adqn.agents import RemoteAgent

    if isinstance(agent, RemoteAgent):
        agent.close()


def _sim_env(args: argparse.Namespace, spec: Any) -> Any:
    from adqn.perception.grid import HeightmapSpec
    from adqn.pickloop.loop import park
    from adqn.sim.env import SimEnv
    from adqn.sim.scene import Scene
    from hardware.config import CellConfig
    from hardware.real_config import load_cell_config

    config = CellConfig() if args.cell is None else load_cell_config(args.cell)
    cameras = _cameras(args, config)
    grid = spec or HeightmapSpec.from_workspace(config.workspace)
    env = SimEnv(config, grid, cameras=cameras, split="test", seed=args.seed)
    try:
        if args.scene is not None:
            env.reset(scene=Scene.load(args.scene))
        else:
            env.reset(kind=args.kind, objects=args.objects, seed=args.seed)
        # The environment leaves the arm at its own rest posture, outside the safety envelope; start
        # where every cycle starts (before the timed run).
        park(env.cell)
    except BaseException:
        env.close()
        raise
    return env


def _behind_safety(sim: Any) -> Any:
    """The simulated cell with its arm behind the same safety layer a real cell's has."""
    from hardware.factory import safe_cell

    return safe_cell(sim)


def _real_cell(args: argparse.Namespace) -> Any:
    from hardware.errors import MissingExtraError
    from hardware.factory import build_cell
    from hardware.real_config import load_cell_config

    try:
        return build_cell("real", load_cell_config(args.cell))
    except MissingExtraError as err:
        raise UserError(f"--backend real: {err}") from err


def _cameras(args: argparse.Namespace, config: Any) -> tuple[str, ...]:
    if args.cameras:
        names = tuple(n.strip() for n in args.cameras.split(",") if n.strip())
        known = [c.name for c in config.cameras]
        unknown = [n for n in names if n not in known]
        if unknown:
            raise UserError(f"--cameras: no camera {unknown} in the cell; it has {known}")
        return names
    real = getattr(config, "real", None)
    if args.backend == "real" and real is not None:
        return tuple(c.name for c in real.cameras)
    fixed = tuple(c.name for c in config.cameras if c.mount == "fixed")
    if not fixed:
        raise UserError("the cell has no fixed camera: name the one to observe with in --cameras")
    return fixed


def _progress(line: Any, *, quiet: bool) -> Any:
    if quiet:
        return None
    tty = sys.stderr.isatty()
    started = time.perf_counter()

    def show(cycle: Any, timeline: Any) -> None:
        text = f"{line(timeline, wall=time.perf_counter() - started)} | {cycle.outcome.value}"
        print(("\r" + text) if tty else text, end="" if tty else "\n", file=sys.stderr, flush=True)

    return show


def _meta(args: argparse.Namespace, env: Any) -> dict[str, Any]:
    settings = {
        k: (str(v) if isinstance(v, Path) else v)
        for k, v in vars(args).items()
        if k not in ("func", "api_key")
    }
    meta: dict[str, Any] = {"backend": args.backend, "settings": settings}
    if env is not None:
        meta["scene"] = (
            {"file": str(args.scene)}
            if args.scene is not None
            else {"kind": args.kind, "objects": args.objects, "seed": args.seed, "split": "test"}
        )
        meta["objects_loaded"] = env.objects_left
    return meta


def _print_result(report: dict[str, Any], path: Path | None, summary: Path | None) -> None:
    from adqn.pickloop.report import time_line

    n = report["counts"]
    success = report["grasp_success"]
    print(f"stopped: {report['stop_reason']} ({report['stop_detail']})")
    print(
        f"picks: {n['picks']} of {n['grasps']} grasps"
        + (f" (grasp success {100 * success:.1f} %)" if success is not None else "")
        + f", {n['drops']} dropped on the way, {n['shifts']} shifts, {n['actions']} actions"
    )
    print(time_line(report))
    print("picks/h below are on the cell timeline t_cell (as executed, pipelined, physical bound):")
    for mode in ("serial", "pipelined", "bound"):
        m = report[mode]
        per = m["seconds_per_action"]
        print(
            f"{mode:>9}: {m['picks_per_hour']:7.1f} picks/h, {m['actions_per_hour']:7.1f} actions/h, "
            f"t_cell {m['total_s']:7.1f} s" + (f", {per:.2f} s/action" if per is not None else "")
        )
    judge = report.get("judge")
    if judge:
        print(
            f"    judge: {judge['in_bin']} of {judge['objects']} objects really in the bin, "
            f"{judge['in_workspace']} left, {judge['lost']} lost (simulator facts)"
        )
    if path is not None:
        print(f"report: {path} (summary: {summary or path.with_suffix('.md')})")
