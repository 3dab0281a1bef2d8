"""The options of `adqn eval` that say where runs execute and what they run on (kept apart from eval.py's
inputs and reporting)."""

from __future__ import annotations

import argparse
from pathlib import Path

from adqn.cli.args import LEVEL_TABLE_HELP, existing_dir, perturb_arg

SUITES = ("paper", "vpg", "packed", "unseen")
SUITE_CHOICES = (*SUITES, "all")


def add_parallel_arguments(parser: argparse.ArgumentParser) -> None:
    """``--workers`` and ``--ray-address`` (where the runs execute), ``--from-runs`` (runs made before)."""
    parser.add_argument(
        "--workers",
        type=int,
        default=2,
        help="runs in parallel: local processes, or Ray tasks with --ray-address (same seeds, same tables)",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help="run the runs as Ray tasks on the cluster at ADDR (auto, HEAD:6379, or local for a Ray started "
        "here; needs the distributed extra)",
    )
    parser.add_argument(
        "--from-runs",
        action="append",
        type=existing_dir,
        default=[],
        metavar="DIR",
        help="gather the runs from earlier evaluations' --out folders instead of running them (repeatable): "
        "every run the other options ask for must be in one of them, with the same seeds, model files and "
        "cell; --timing-repeats then times each method's decisions here, apart from those runs",
    )


def add_suite_arguments(parser: argparse.ArgumentParser) -> None:
    """``--suite``, ``--timing-repeats``, ``--perturb``, ``--level-table`` and ``--record``."""
    parser.add_argument(
        "--perturb",
        action="append",
        type=perturb_arg,
        default=[],
        metavar="KEY=VALUE",
        help="a cell unlike what it believes, drawn per run seed (repeatable): camera_mm, camera_deg "
        "(calibration), depth_noise, depth_holes (x D435), height_mm, tilt_deg, brightness, color_cast",
    )
    parser.add_argument(
        "--level-table",
        action="store_true",
        help=LEVEL_TABLE_HELP,
    )
    parser.add_argument(
        "--suite",
        choices=SUITE_CHOICES,
        default=None,
        help="the case suite(s), one Table 2 each: paper (--cases DIR, or the committed cases), vpg "
        "(--vpg-cases DIR, or the shipped ones), packed (the tray cases), unseen (clutter of shapes outside "
        "the training ranges) or all (default: paper, plus vpg with --vpg-cases)",
    )
    parser.add_argument(
        "--timing-repeats",
        type=int,
        default=7,
        help="decisions timed per method before the runs, on one fixed observation; Table 2's inference "
        "time is their median (0: use the times measured during the runs)",
    )
    parser.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="DIR",
        help="write every run as a Rerun recording, DIR/SUITE-METHOD-CASE-runK.rrd (needs the view extra; "
        "`adqn view` opens one): views, heightmaps, Q maps, ranked and chosen actions, outcomes",
    )
