"""`adqn calibrate`: hand-eye calibration of a camera on the robot (sim or real), offline solve, verify.

A run logs one line per pose, then prints its verdict figure by figure (``translation error 0.10 +/- 0.20
mm (threshold 2.0 mm): PASS``) and ``verdict: PASS`` or ``verdict: FAIL`` (exit status 1). The report
(``--report``, by default beside ``--out``) holds the whole result either way; the calibration file itself
is written only on PASS, because a cell uses whatever transform that file holds.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from adqn.cli.args import existing_dir, existing_file
from adqn.cli.calibrate_solve import (
    add_board_options,
    add_threshold_options,
    board_from_args,
    thresholds_from_args,
)
from adqn.cli.main import UserError


def register(subparsers: Any) -> None:
    """Add the ``calibrate`` subcommand with its ``solve`` and ``verify`` actions."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "calibrate",
        help="hand-eye calibration of a camera on the Rizon 4",
        description="Move the robot through diverse poses that keep a ChArUco board in view, capture, and "
        "solve the hand-eye transform (every OpenCV closed form, then a joint refinement of the "
        "reprojection error, the corners undistorted with the lens distortion the camera reports), and "
        "print PASS or FAIL against the thresholds below (exit status 1 on FAIL). "
        "In simulation a textured board lies on the table and the wrist camera is mounted with a known "
        "error, so the translation and rotation thresholds apply to the error against the true mount; on a "
        "real cell, with no ground truth, to the 95 % bootstrap radius of the answer. The calibration file "
        "is written only on PASS; the report (--report) is written either way.",
    )
    _cell_options(parser)
    parser.add_argument(
        "--out", type=Path, default=None, help="calibration file to write on PASS (.json or .yaml)"
    )
    parser.add_argument(
        "--report",
        type=Path,
        default=None,
        help="JSON report of the run, the whole result and its verdict, written on PASS and FAIL "
        "(default: OUT with .report.json beside --out)",
    )
    add_threshold_options(parser)
    parser.add_argument("--mode", choices=["eye_in_hand", "eye_to_hand"], default="eye_in_hand")
    parser.add_argument("--poses", type=existing_file, default=None, help="poses file (default: generated)")
    parser.add_argument("--n-poses", type=int, default=20, help="poses to generate")
    parser.add_argument("--record", type=Path, default=None, help="also save the samples for `solve`")
    _mount_error_option(parser)
    add_board_options(parser)
    parser.set_defaults(func=run)
    actions = parser.add_subparsers(dest="calibrate_command", metavar="ACTION")

    from adqn.cli.calibrate_solve import register_solve

    register_solve(actions)

    verify = actions.add_parser(
        "verify",
        help="check a calibration against the table plane",
        description="Fit the table plane in the base frame from one depth frame of the calibrated camera "
        "(Open3D RANSAC) and report its offset and tilt against the cell's table height; with --samples, "
        "also reproject the board corners into recorded captures.",
    )
    verify.add_argument("calibration", type=existing_file, help="calibration file")
    _cell_options(verify)
    verify.add_argument(
        "--samples", type=existing_dir, default=None, help="recorded samples to reproject into"
    )
    _mount_error_option(verify)
    verify.set_defaults(func=run_verify)


def _mount_error_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--mount-error",
        type=float,
        nargs=2,
        default=(4.0, 1.5),
        metavar=("MM", "DEG"),
        help="sim only: how far the simulated camera sits from its nominal mount (direction from --seed)",
    )


def _cell_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", choices=["sim", "real"], default="sim", help="which cell")
    parser.add_argument(
        "--cell", type=existing_file, default=None, help="cell YAML (required for --backend real)"
    )
    parser.add_argument("--camera", default="wrist", help="camera to calibrate (a name in the cell config)")
    parser.add_argument("--seed", type=int, default=0, help="sim only: noise seed")


def run(args: argparse.Namespace) -> int:
    """Calibrate on the chosen cell."""
    from calibration import CalibrationError
    from calibration.verdict import judge

    if args.backend == "sim" and args.mode != "eye_in_hand":
        raise UserError(
            "the simulated cell calibrates the wrist camera (eye_in_hand); use --mode eye_in_hand"
        )
    thresholds = thresholds_from_args(args)
    report_path = _report_path(args)
    config, cell, true_mount = _build(args, perturb=args.backend == "sim")
    X_guess = _nominal(args).camera(args.camera).T_mount_cam
    try:
        calibration = _calibrate_on_cell(args, config, cell, X_guess, thresholds)
    except CalibrationError as err:
        # Nothing to judge (no board, too few views, degenerate motion): say why; --record kept the samples.
        print(f"calibration failed: {err}")
        print("verdict: FAIL")
        return 1
    result = calibration.result
    verdict = judge(result, thresholds, true_mount=true_mount)
    written = None
    if verdict.passed and args.out is not None:
        written = str(result.save(args.out))
    summary = _summary(
        calibration, thresholds, verdict, written=written, X_guess=X_guess, true_mount=true_mount
    )
    if report_path is not None:
        report_path.parent.mkdir(parents=True, exist_ok=True)
        report_path.write_text(json.dumps({**summary, "result": result.to_dict()}, indent=2) + "\n")
    _print_verdict(summary, verdict.lines(), out=args.out, report=report_path)
    return 0 if verdict.passed else 1


def _calibrate_on_cell(
    args: argparse.Namespace, config: Any, cell: Any, X_guess: Any, thresholds: Any
) -> Any:
    """Connect, place (simulation) or guess (real cell) the board, run the poses and solve; disconnect."""
    from calibration.cell_run import place_sim_board, run_on_cell
    from calibration.pipeline import SolverSettings
    from calibration.poses import PoseGenerationConfig, load_poses
    from calibration.result import QualityLimits
    from hardware.transforms import make_transform

    board = board_from_args(args)
    workspace = config.workspace
    center = (float(workspace.center[0]), float(workspace.center[1]))
    try:
        cell.connect()
        if args.backend == "sim":
            Y_guess = place_sim_board(cell, board, center_xy=center)
        else:
            # A rough guess is enough: the board lies face up near the workspace centre.
            width, height = board.size
            Y_guess = make_transform(
                [[1, 0, 0], [0, -1, 0], [0, 0, -1]], [center[0] - width / 2, center[1] + height / 2, 0.0]
            )
        return run_on_cell(
            cell,
            camera=args.camera,
            mode=args.mode,
            board=board,
            X_guess=X_guess,
            Y_guess=Y_guess,
            poses=load_poses(args.poses) if args.poses else None,
            pose_config=PoseGenerationConfig(n_poses=args.n_poses, seed=args.seed),
            settings=SolverSettings(limits=QualityLimits(max_rms_px=thresholds.max_rms_px)),
            record_dir=args.record,
            output=None,  # written by run(), on PASS only
            progress=lambda line: print(line, flush=True),
        )
    finally:
        cell.disconnect()


def _summary(
    calibration: Any, thresholds: Any, verdict: Any, *, written: str | None, X_guess: Any, true_mount: Any
) -> dict[str, Any]:
    """What the report and the printout say of a calibration (and, in simulation, its true error)."""
    from calibration.cell_run import transform_error

    result = calibration.result
    summary: dict[str, Any] = {
        "mode": result.mode,
        "method": result.method,
        "views_used": len(result.views),
        "views_rejected": len(result.rejected),
        "rms_px": round(result.rms_px, 3),
        "sigma_translation_mm": [round(v, 3) for v in result.sigma_translation_mm],
        "sigma_rotation_deg": [round(v, 4) for v in result.sigma_rotation_deg],
        "failures": list(result.failures),
        "written": written,
        "poses": len(calibration.poses),
        "poses_skipped": [{"index": s.index, "reason": s.reason} for s in calibration.capture.skipped],
        "thresholds": asdict(thresholds),
        "verdict": verdict.to_dict(),
    }
    if true_mount is not None:
        mm, deg = transform_error(result.T, true_mount)
        nominal_mm, nominal_deg = transform_error(X_guess, true_mount)
        summary["error_vs_true_mount"] = {"mm": round(mm, 3), "deg": round(deg, 4)}
        summary["nominal_mount_error"] = {"mm": round(nominal_mm, 3), "deg": round(nominal_deg, 4)}
    return summary


def _report_path(args: argparse.Namespace) -> Path | None:
    if args.report is not None:
        return Path(args.report)
    if args.out is not None:
        return Path(args.out).with_name(Path(args.out).stem + ".report.json")
    return None


def _print_verdict(
    summary: dict[str, Any], lines: list[str], *, out: Path | None, report: Path | None
) -> None:
    print(
        f"{summary['views_used']} views used, {summary['views_rejected']} rejected, "
        f"{len(summary['poses_skipped'])} of {summary['poses']} poses skipped before moving; "
        f"{summary['method']}"
    )
    nominal = summary.get("nominal_mount_error")
    if nominal is not None:
        print(f"the simulated camera sits {nominal['mm']} mm / {nominal['deg']} deg off its nominal mount")
    for line in lines:
        print(line)
    if summary["written"] is not None:
        print(f"calibration: {summary['written']}")
    elif out is not None:
        print(f"calibration NOT written to {out}: it did not pass (a cell would use it)")
    if report is not None:
        print(f"report: {report} (the whole result and its verdict)")


def run_verify(args: argparse.Namespace) -> int:
    """Table plane (and optional board reprojection) with a calibration file."""
    from calibration.recording import load_samples
    from calibration.result import HandEyeResult
    from calibration.verify import fit_table_plane, reproject_board
    from hardware.primitives import move_to_observation

    result = HandEyeResult.load(args.calibration)
    # In simulation the camera carries the same mounting error (same --mount-error and --seed) as when
    # it was calibrated, so the check sees what the calibration should have found.
    config, cell, _ = _build(args, perturb=args.backend == "sim")
    try:
        cell.connect()
        if config.camera(args.camera).mount == "flange":
            move_to_observation(cell)
        frame = cell.cameras[args.camera].capture()
        T_base_cam = result.T_base_cam(cell.arm.flange_pose() if result.mode == "eye_in_hand" else None)
    finally:
        cell.disconnect()
    plane = fit_table_plane(frame, expected_height=config.table_height, T_base_cam=T_base_cam)
    report: dict[str, Any] = {
        "table_offset_mm": round(plane.offset_m * 1000, 2),
        "table_tilt_deg": round(plane.tilt_deg, 3),
        "plane_rms_mm": round(plane.rms_m * 1000, 2),
        "passed": plane.passed(),
    }
    if args.samples is not None:
        recorded = load_samples(args.samples)
        reprojection = reproject_board(result, recorded.samples, distortion=recorded.distortion)
        report["board_reprojection_rms_px"] = round(reprojection.rms_px, 3)
    print(json.dumps(report, indent=2))
    return 0 if plane.passed() else 1


def _nominal(args: argparse.Namespace) -> Any:
    from hardware.config import CellConfig
    from hardware.real_config import load_cell_config

    if args.backend == "real":
        if args.cell is None:
            raise UserError("--backend real needs --cell cell.yaml")
        return load_cell_config(args.cell)
    return load_cell_config(args.cell) if args.cell else CellConfig()


def _build(args: argparse.Namespace, *, perturb: bool) -> tuple[Any, Any, Any]:
    """(config, cell, true mount or None). In simulation the camera may be mounted off its nominal pose."""
    import numpy as np

    from hardware.factory import build_cell
    from hardware.transforms import make_transform, matrix_to_pose

    config = _nominal(args)
    try:
        mount = config.camera(args.camera)
    except KeyError as err:
        raise UserError(str(err)) from err
    true_mount = None
    if perturb:
        mm, deg = args.mount_error
        rng = np.random.default_rng(args.seed)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        offset = rng.normal(size=3)
        offset *= mm / 1000 / np.linalg.norm(offset)
        angle = np.radians(deg)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
        true_mount = mount.T_mount_cam @ make_transform(R, offset)
        position, quat = matrix_to_pose(true_mount)
        moved = mount.model_copy(
            update={"position": tuple(position), "quat_xyzw": tuple(quat), "noise": True}
        )
        config = config.model_copy(
            update={"cameras": [moved if c.name == mount.name else c for c in config.cameras]}
        )
    from hardware.errors import MissingExtraError

    try:
        cell = build_cell(args.backend, config, require_calibration=False, seed=args.seed)
    except MissingExtraError as err:
        raise UserError(f"--backend {args.backend}: {err}") from err
    return config, cell, true_mount
