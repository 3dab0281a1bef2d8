"""The `adqn` console script.

Each subcommand lives in its own module exposing ``register(subparsers)`` and a ``run(args) -> int``
bound as the parser's default ``func``. Modules import heavy dependencies inside ``run`` so that
``adqn --help`` and every usage error (checked by argparse, see :mod:`adqn.cli.args`) answer at once.
Logging is configured here, once, for every command; packages only call ``logging.getLogger(__name__)``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence
from typing import NoReturn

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
    "check_frame",
    "doctor",
    "view",
)


LOG_LEVELS = ("debug", "info", "warning", "error")
LOG_FORMAT = "%(asctime)s %(levelname)-7s %(name)s: %(message)s"


class UserError(Exception):
    """A mistake in the command line or its inputs: printed without a traceback, exit code 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are two lines: what is wrong, and where the help is.

    argparse's own error prints the whole usage first, a dozen lines for the larger subcommands, which
    buries the one line that matters.
    """

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE`` and a pointer to ``--help``; exit 2."""
        self.exit(2, f"{self.prog}: error: {message}\n(see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every subcommand registered."""
    parser = Parser(
        prog="adqn",
        description="Attention-DQN grasping cell: simulate, train, evaluate, export, serve, calibrate.",
    )
    parser.add_argument("--version", action="version", version=f"adqn {__version__}")
    parser.add_argument(
        "--log-level", choices=LOG_LEVELS, default="info", help="messages shown on stderr (default info)"
    )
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
    configure_logging(args.log_level)
    try:
        return int(args.func(args) or 0)
    except (UserError, FileNotFoundError, FileExistsError, ValueError) as err:
        # Bad input: say what is wrong, no traceback. Anything else is a bug and keeps its traceback.
        print(f"adqn {args.command}: error: {_one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"adqn {args.command}: interrupted", file=sys.stderr)
        return 130


def configure_logging(level: str) -> None:
    """Log records of every package at ``level`` and above to stderr, one compact line each."""
    logging.basicConfig(level=level.upper(), format=LOG_FORMAT, datefmt="%H:%M:%S", stream=sys.stderr)
    # Third-party libraries stay at warning unless debugging: their info lines are not the cell's news.
    if level != "debug":
        for name in ("matplotlib", "PIL", "httpx", "httpcore", "urllib3"):
            logging.getLogger(name).setLevel(logging.WARNING)


def _one_line(err: Exception) -> str:
    """An error's message on one line; a pydantic validation error as ``field: problem`` pairs."""
    errors = getattr(err, "errors", None)
    if callable(errors) and type(err).__name__ == "ValidationError":
        return "; ".join(
            f"{'.'.join(str(part) for part in e['loc']) or 'value'}: {e['msg']}" for e in errors()
        )
    return " ".join(str(err).split())


if __name__ == "__main__":
    # Run as `python -m adqn.cli.main`, this file is __main__, a second copy of the module: the subcommands'
    # UserError is the one of adqn.cli.main, so that module's main() must be the one that catches it.
    from adqn.cli.main import main as package_main

    sys.exit(package_main())
