"""Argument types of the console script: paths checked while the command line is parsed.

Each function is an argparse ``type=``: it returns the value as a :class:`~pathlib.Path` or raises
:class:`argparse.ArgumentTypeError`, which argparse reports as ``adqn CMD: error: argument --x: ...``
with exit code 2, before any subcommand imports torch or PyBullet.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from adqn.model.checkpoint import CHECKPOINT_NAME, checkpoint_problem

MODEL_KINDS = "an .onnx file (with its card), a checkpoint .pt or a run folder"


def existing_file(value: str) -> Path:
    """A path that must name an existing file."""
    path = Path(value)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{value} is a folder; give a file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no such file: {value} (check the path)")
    return path


def millimetres(value: str) -> float:
    """A length in mm, at least 0, returned in metres."""
    try:
        mm = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a number of millimetres") from None
    if not mm >= 0 or mm == float("inf"):
        raise argparse.ArgumentTypeError(f"{value} mm: give a finite length of at least 0 mm")
    return mm / 1000.0


def existing_dir(value: str) -> Path:
    """A path that must name an existing folder."""
    path = Path(value)
    if path.is_file():
        raise argparse.ArgumentTypeError(f"{value} is a file; give a folder")
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"no such folder: {value} (check the path)")
    return path


def checkpoint_source(value: str) -> Path:
    """A training checkpoint: a .pt file, or a run folder holding checkpoints/latest.pt."""
    path = Path(value)
    problem = _checkpoint_source_problem(path)
    if problem is not None:
        raise argparse.ArgumentTypeError(f"{problem}: give a run folder or a .pt checkpoint")
    return path


def model_source(value: str) -> Path:
    """A model to run: an ONNX file with its card beside it, a checkpoint .pt or a run folder."""
    path = Path(value)
    if path.suffix == ".onnx" and path.is_file():
        card = path.with_suffix(".json")
        if not card.is_file():
            raise argparse.ArgumentTypeError(
                f"{value} has no model card {card.name} beside it: export models with `adqn export`"
            )
        return path
    problem = _checkpoint_source_problem(path)
    if problem is not None:
        problem = problem.replace("not a training checkpoint", "not a model")
        raise argparse.ArgumentTypeError(f"{problem}: give {MODEL_KINDS}")
    return path


def _checkpoint_source_problem(path: Path) -> str | None:
    if path.is_dir():
        if (path / "checkpoints" / CHECKPOINT_NAME).is_file():
            return None
        return (
            f"{path} holds no checkpoints/{CHECKPOINT_NAME} (not a run folder, or its run has not "
            "reached its first checkpoint)"
        )
    if not path.exists():
        return f"no such file or folder: {path}"
    return checkpoint_problem(path)


def perturb_arg(value: str) -> str:
    """A ``--perturb KEY=VALUE`` item of :mod:`adqn.sim.perturb`, checked now (returned as given)."""
    from adqn.sim.perturb import PerturbationError, parse_perturbations

    try:
        parse_perturbations([value])
    except PerturbationError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return value


# What --level-table does, for every command that fuses camera views (eval, pick-loop, serve).
LEVEL_TABLE_HELP = (
    "level each camera's view on the table before fusion: correct its believed tilt and height by the "
    "table plane it sees, where the correction is within 3 deg and 15 mm and at least 40 %% of the view is "
    "table (adqn.perception.leveling; yaw and x, y stay as believed)"
)


def require_rerun(option: str) -> None:
    """Refuse ``option`` (a recording flag) at once where rerun-sdk is missing, before any run starts.

    Raises:
        UserError: saying which extra installs it.
    """
    from adqn.cli.main import UserError
    from adqn.recording.sdk import ViewerUnavailableError, import_rerun

    try:
        import_rerun()
    except ViewerUnavailableError as err:
        raise UserError(f"{option}: {err}") from err
