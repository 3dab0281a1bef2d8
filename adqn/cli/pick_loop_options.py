"""The options of `adqn pick-loop`, by group (kept apart from pick_loop.py's running and reporting)."""

from __future__ import annotations

import argparse
from pathlib import Path

from adqn.cli.args import LEVEL_TABLE_HELP, existing_file, millimetres


def add_cell_arguments(parser: argparse.ArgumentParser) -> None:
    """The cell and, in simulation, its scene."""
    cell = parser.add_argument_group("cell")
    cell.add_argument("--backend", choices=["sim", "real"], default="sim", help="simulated or physical cell")
    cell.add_argument("--level-table", action="store_true", help=LEVEL_TABLE_HELP)
    cell.add_argument(
        "--cell", type=existing_file, default=None, help="cell YAML (required for --backend real)"
    )
    cell.add_argument(
        "--cameras", default=None, help="comma-separated camera names (default: the fixed ones)"
    )
    scene = parser.add_argument_group("scene (simulation)")
    scene.add_argument(
        "--scene",
        type=existing_file,
        default=None,
        help="scene JSON (default: a random clutter), e.g. DIR/case-00-clutter.json of a case folder built "
        "by `adqn sim cases` (DIR/index.json, one scene per case, DIR/objects/ with the object files the "
        "scenes name relative to themselves, pinned by sha256)",
    )
    scene.add_argument("--objects", type=int, default=10, help="objects of the random clutter (test split)")
    scene.add_argument("--kind", choices=["clutter", "adhesive", "stack"], default="clutter")
    scene.add_argument("--seed", type=int, default=0, help="scene and camera-noise seed")


def add_agent_arguments(parser: argparse.ArgumentParser) -> None:
    """Who decides: a scripted agent, a model in process or a grasp server."""
    decide = parser.add_argument_group("agent (one of)")
    who = decide.add_mutually_exclusive_group()
    who.add_argument(
        "--agent", choices=["heuristic", "random"], default=None, help="a scripted agent instead of a model"
    )
    who.add_argument(
        "--model",
        type=existing_file,
        default=None,
        help="ONNX model run in process, its card beside it (default: the shipped models/adqn.onnx; "
        "without it or its card, the scripted heuristic agent, with a warning)",
    )
    who.add_argument("--server", default=None, metavar="URL", help="grasp server, e.g. http://127.0.0.1:8000")
    decide.add_argument("--api-key", default=None, help="X-API-Key for --server")
    decide.add_argument("--timeout", type=float, default=10.0, help="seconds per server request")
    decide.add_argument("--retries", type=int, default=3, help="retries of a failed server request")
    decide.add_argument("--backoff", type=float, default=0.5, help="first retry delay, doubling, s")
    decide.add_argument("--primitives", default="shift,grasp", help="primitives a model may choose")
    decide.add_argument("--top-k", type=int, default=10, help="ranked actions asked for")
    decide.add_argument("--threads", type=int, default=None, help="onnxruntime threads for --model")


def add_stop_arguments(parser: argparse.ArgumentParser) -> None:
    """When the loop stops, and how the cell moves."""
    stop = parser.add_argument_group("stopping")
    stop.add_argument("--picks", type=int, default=None, help="stop after this many picks")
    stop.add_argument("--duration", type=float, default=None, help="stop after this many s of cell time")
    stop.add_argument("--max-actions", type=int, default=30, help="stop after this many actions")
    stop.add_argument(
        "--serial",
        action="store_true",
        help="observe and decide only once the release has ended (default: pipelined, the next frame "
        "captured during the carry once the arm has left the fixed cameras' view and decided on in a worker "
        "thread while the arm moves on; the same checks, faster)",
    )
    stop.add_argument(
        "--blend",
        action="store_true",
        help="move like a fast cell: a grasp passes the pre-grasp pose descending and lifts straight into "
        "the carry to the bin (default: the arm stops at every via point; blended grasps lost the learned "
        "policy grasp success in BENCHMARKS.md's pick loop, so they are not the default yet)",
    )
    stop.add_argument(
        "--jaw-clearance",
        type=millimetres,
        default=None,
        metavar="MM",
        help="open each grasp only as wide as the heightmap shows the object between the fingers, MM beside "
        "each pad (default: the whole stroke)",
    )


def add_output_arguments(parser: argparse.ArgumentParser) -> None:
    """What is counted and written."""
    timing = parser.add_argument_group("timing and output")
    timing.add_argument(
        "--capture-time",
        type=float,
        default=None,
        help="seconds counted per captured frame (default: 1/30, a real D435, in simulation; measured on "
        "a real cell); 0 ignores capture",
    )
    timing.add_argument(
        "--min-coverage", type=float, default=0.5, help="fraction of the workspace an observation must see"
    )
    timing.add_argument(
        "--report",
        type=Path,
        default=None,
        help="JSON report to write; the markdown summary and two PNGs (REPORT-timeline.png: each cycle's "
        "phases; REPORT-rate.png: picks per hour over cell time) go beside it",
    )
    timing.add_argument(
        "--summary", type=Path, default=None, help="markdown summary path (default: REPORT.md)"
    )
    timing.add_argument("--record", type=Path, default=None, help="folder to save every cycle's data in")
    timing.add_argument("--quiet", action="store_true", help="no live progress line")
