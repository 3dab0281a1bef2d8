"""`adqn calibrate solve`: an offline solve of recorded images or of a pose-pair file, with its verdict.

Both inputs go through the same screening, robust fit, outlier rejection and uncertainty. The run prints
its progress, then each judged figure with its threshold and ``verdict: PASS`` or ``verdict: FAIL`` (exit
status 1); the calibration file (and ``--ros-out``) is written only on PASS, the report either way.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from adqn.cli.args import existing_dir, existing_file
from adqn.cli.main import UserError

DICTIONARY_HINT = "OpenCV ArUco dictionary, e.g. DICT_5X5_100, DICT_4X4_50, DICT_6X6_250"


def add_board_options(parser: argparse.ArgumentParser) -> None:
    """Options that describe the printed target (defaults: the project's A4 ChArUco board)."""
    board = parser.add_argument_group("board (measure the print: printers scale)")
    board.add_argument("--board-kind", choices=["charuco", "checkerboard"], default="charuco")
    board.add_argument(
        "--board-squares", type=int, nargs=2, default=(11, 8), metavar=("X", "Y"), help="squares along x, y"
    )
    board.add_argument("--square-length", type=float, default=0.025, help="square side, m (default 0.025)")
    board.add_argument("--marker-length", type=float, default=0.018, help="ArUco marker side, m (0.018)")
    board.add_argument("--dictionary", default="DICT_5X5_100", help=DICTIONARY_HINT)
    board.add_argument("--legacy-pattern", action="store_true", help="board printed by OpenCV before 4.6")


def board_from_args(args: argparse.Namespace) -> Any:
    """The BoardSpec the options describe.

    Raises:
        UserError: for an inconsistent board (the message says which option to fix).
    """
    from pydantic import ValidationError

    from calibration.board import BoardSpec

    try:
        return BoardSpec(
            kind=args.board_kind,
            squares_x=args.board_squares[0],
            squares_y=args.board_squares[1],
            square_length=args.square_length,
            marker_length=args.marker_length,
            dictionary=args.dictionary,
            legacy_pattern=args.legacy_pattern,
        )
    except ValidationError as err:
        problems = "; ".join(str(e["msg"]) for e in err.errors())
        raise UserError(f"board options: {problems}") from err


def add_threshold_options(parser: argparse.ArgumentParser) -> None:
    """The verdict thresholds (PASS needs every one)."""
    from calibration.thresholds import Thresholds

    defaults = Thresholds()
    verdict = parser.add_argument_group("verdict thresholds (PASS needs every one)")
    verdict.add_argument(
        "--max-rms-px",
        type=float,
        default=defaults.max_rms_px,
        help="reprojection RMS over the used views, px (default: %(default)s)",
    )
    verdict.add_argument(
        "--max-translation-mm",
        type=float,
        default=defaults.max_translation_mm,
        help="translation error vs the true mount (sim) or 95 %% bootstrap radius (real), mm "
        "(default: %(default)s)",
    )
    verdict.add_argument(
        "--max-rotation-deg",
        type=float,
        default=defaults.max_rotation_deg,
        help="rotation error vs the true mount (sim) or 95 %% bootstrap radius (real), deg "
        "(default: %(default)s)",
    )


def thresholds_from_args(args: argparse.Namespace) -> Any:
    """The verdict thresholds of the options (each must be positive)."""
    from calibration.thresholds import Thresholds

    for name in ("max_rms_px", "max_translation_mm", "max_rotation_deg"):
        value = getattr(args, name)
        if not value > 0:
            raise UserError(f"--{name.replace('_', '-')} must be a positive threshold, got {value}")
    return Thresholds(
        max_rms_px=args.max_rms_px,
        max_translation_mm=args.max_translation_mm,
        max_rotation_deg=args.max_rotation_deg,
    )


def register_solve(actions: Any) -> None:
    """Add the ``solve`` action."""
    solve = actions.add_parser(
        "solve",
        help="solve recorded samples or a pose-pair file",
        description="Solve a --record folder (images and flange poses) or --pairs FILE (flange and target "
        "poses from your own detector; format: format: adqn-pose-pairs/1, a 'pairs' list of T_base_flange, "
        "T_cam_target and an optional 6 x 6 'covariance' or 'sigma'). Prints PASS or FAIL against the "
        "thresholds (on the 95 %% radius: there is no ground truth offline); writes --out only on PASS.",
    )
    solve.add_argument(
        "samples", type=existing_dir, nargs="?", default=None, help="folder written by --record"
    )
    solve.add_argument("--pairs", type=existing_file, default=None, help="pose-pair file (.json or .yaml)")
    solve.add_argument("--out", type=Path, default=None, help="calibration file to write on PASS")
    solve.add_argument("--ros-out", type=Path, default=None, help="also write easy_handeye YAML on PASS")
    solve.add_argument("--report", type=Path, default=None, help="JSON report (default: beside --out)")
    solve.add_argument("--mode", choices=["eye_in_hand", "eye_to_hand"], default=None)
    solve.add_argument("--camera-frame", default="camera", help="camera optical frame name in the file")
    solve.add_argument(
        "--distortion",
        type=float,
        nargs=5,
        default=None,
        metavar=("K1", "K2", "P1", "P2", "K3"),
        help="lens distortion of the recorded images (default: the recording's distortion.json, which "
        "`adqn calibrate --record` writes from what the camera reports; else none)",
    )
    solve.add_argument(
        "--distortion-model",
        choices=["opencv", "inverse_brown_conrady"],
        default="opencv",
        help="opencv (cv2 convention) or inverse_brown_conrady (librealsense's D435 colour model)",
    )
    solve.add_argument("--quiet", action="store_true", help="no progress lines")
    add_board_options(solve)
    add_threshold_options(solve)
    solve.set_defaults(func=run_solve)


def run_solve(args: argparse.Namespace) -> int:
    """Solve offline, print the verdict, write the files on PASS."""
    from calibration import CalibrationError
    from calibration.verdict import judge

    if (args.samples is None) == (args.pairs is None):
        raise UserError("give a recording folder or --pairs FILE, one of the two")
    thresholds = thresholds_from_args(args)
    progress = None if args.quiet else (lambda line: print(line, flush=True))
    try:
        result = _solve(args, thresholds, progress)
    except CalibrationError as err:
        print(f"calibration failed: {err}")
        print("verdict: FAIL")
        return 1
    verdict = judge(result, thresholds)
    written = []
    if verdict.passed:
        from calibration.ros import save_easy_handeye

        written = [str(result.save(args.out))] if args.out is not None else []
        written += [str(save_easy_handeye(result, args.ros_out))] if args.ros_out is not None else []
    report = args.report or (args.out.with_name(args.out.stem + ".report.json") if args.out else None)
    if report is not None:
        report.parent.mkdir(parents=True, exist_ok=True)
        summary = {"verdict": verdict.to_dict(), "written": written, "result": result.to_dict()}
        report.write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"{len(result.views)} views used, {len(result.rejected)} rejected ({result.source}); {result.method}"
    )
    for line in verdict.lines():
        print(line)
    for path in written:
        print(f"calibration: {path}")
    if not written and (args.out or args.ros_out):
        print(f"calibration NOT written to {args.out or args.ros_out}: it did not pass (a cell would use it)")
    if report is not None:
        print(f"report: {report}")
    return 0 if verdict.passed else 1


def _solve(args: argparse.Namespace, thresholds: Any, progress: Any) -> Any:
    from calibration.lens import LensDistortion
    from calibration.pairs import load_pose_pairs, solve_pose_pairs
    from calibration.pipeline import SolverSettings
    from calibration.recording import calibrate_recording
    from calibration.result import QualityLimits

    settings = SolverSettings(limits=QualityLimits(max_rms_px=thresholds.max_rms_px))
    if args.pairs is not None:
        pairs, file_mode = load_pose_pairs(args.pairs)
        return solve_pose_pairs(
            pairs,
            mode=args.mode or file_mode or "eye_in_hand",
            settings=settings,
            camera_frame=args.camera_frame,
            progress=progress,
        )
    distortion = None
    if args.distortion is not None:
        distortion = LensDistortion(model=args.distortion_model, coefficients=tuple(args.distortion))
    return calibrate_recording(
        args.samples,
        mode=args.mode or "eye_in_hand",
        board=board_from_args(args),
        settings=settings,
        distortion=distortion,
        camera_frame=args.camera_frame,
        progress=progress,
    )
