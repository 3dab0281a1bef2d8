"""`adqn demo`: the shipped ADQN model picking a 10-object test scene in the simulated cell.

It runs ``adqn pick-loop`` on ``models/adqn.onnx`` (with its card ``models/adqn.json``) and prints picks
per hour and grasp success. Without that model it runs the scripted heuristic agent instead, and says so.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import Any

from adqn import SHIPPED_MODEL
from adqn.cli.args import existing_file


def register(subparsers: Any) -> None:
    """Add the ``demo`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "demo",
        help="the shipped model picking a 10-object test scene in simulation (a minute or two)",
        description="Run the pick loop with the shipped ADQN model (models/adqn.onnx) on a random 10-object "
        "clutter of test-split objects in the simulated cell and print picks per hour and grasp success. "
        "Without the model file the scripted heuristic agent runs instead.",
    )
    parser.add_argument("--objects", type=int, default=10, help="objects in the scene")
    parser.add_argument("--seed", type=int, default=0, help="scene seed")
    parser.add_argument("--max-actions", type=int, default=25, help="stop after this many actions")
    parser.add_argument(
        "--model",
        type=existing_file,
        default=SHIPPED_MODEL,
        help="ONNX model (default: the shipped one; without it the heuristic agent runs)",
    )
    parser.add_argument("--report", type=Path, default=None, help="JSON report to write (markdown beside it)")
    parser.add_argument("--record", type=Path, default=None, help="folder to save every cycle's data in")
    parser.set_defaults(func=run)


def demo_argv(args: argparse.Namespace) -> list[str]:
    """The ``adqn pick-loop`` arguments the demo runs."""
    from adqn.agents import model_available

    argv = ["--objects", str(args.objects), "--seed", str(args.seed), "--max-actions", str(args.max_actions)]
    if model_available(args.model):
        argv += ["--model", str(args.model)]
    else:
        argv += ["--agent", "heuristic"]
    if args.report is not None:
        argv += ["--report", str(args.report)]
    if args.record is not None:
        argv += ["--record", str(args.record)]
    return argv


def run(args: argparse.Namespace) -> int:
    """Run the pick loop with the shipped model, or the heuristic agent when there is none."""
    from adqn.agents import model_available
    from adqn.cli import pick_loop

    argv = demo_argv(args)
    if model_available(args.model):
        print(f"demo: the ADQN model {args.model} in the simulated cell")
    else:
        print(
            f"demo: no trained model at {args.model} "
            f"(or its card {args.model.with_suffix('.json').name}) yet: "
            "running the scripted HEURISTIC agent instead, not a learned policy; export a model with "
            "`adqn export` to see ADQN"
        )
    print(f"demo: adqn pick-loop {shlex.join(argv)}")
    parser = argparse.ArgumentParser(prog="adqn")
    pick_loop.register(parser.add_subparsers())
    return pick_loop.run(parser.parse_args(["pick-loop", *argv]))
