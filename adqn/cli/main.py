"""The `adqn` console script.

Each subcommand lives in its own module exposing ``register(subparsers)`` and a ``run(args) -> int``
bound as the parser's default ``func``. Modules import heavy dependencies inside ``run`` so that
``adqn --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from adqn import __version__

SUBCOMMANDS = (
    "demo",
    "sim",
    "train",
    "eval",
    "export",
    "serve",
    "pick_loop",
    "calibrate",
    "doctor",
)


class UserError(Exception):
    """A mistake in the command line or its inputs: printed without a traceback, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="adqn",
        description="Attention-DQN grasping cell: simulate, train, evaluate, export, serve, calibrate.",
    )
    parser.add_argument("--version", action="version", version=f"adqn {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        module = importlib.import_module(f"adqn.cli.{name}")
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (UserError, FileNotFoundError, FileExistsError, ValueError) as err:
        # Bad input: say what is wrong, no traceback. Anything else is a bug and keeps its traceback.
        print(f"adqn {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"adqn {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
