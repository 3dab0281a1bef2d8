"""`adqn check-frame`: is a camera's frame, with its meta, one the model can act on? What to fix if not."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from adqn.cli.args import existing_file, model_source
from adqn.cli.main import UserError


def register(subparsers: Any) -> None:
    """Add the ``check-frame`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "check-frame",
        help="check a camera frame and its pose against the model's table and workspace",
        description="Read one view (colour PNG, depth as a 16-bit PNG with meta.depth_scale or a float32 "
        ".npy in metres, and the meta JSON with intrinsics and T_base_cam, as `adqn sim render` writes "
        "them), fit the table plane, and report its height and tilt in the base frame against the model's "
        "table, the share of the workspace the frame covers and anything standing above the height range. "
        "Ends with OK or the first thing to fix (exit 1). --overlay draws the workspace (and with --model "
        "the top actions) on the colour image; --propose-pose writes a bring-up T_base_cam from the table "
        "fit, which is not a calibration.",
    )
    parser.add_argument("--color", type=existing_file, required=True, help="8-bit RGB PNG")
    parser.add_argument("--depth", type=existing_file, required=True, help="16-bit PNG or float32 .npy (m)")
    parser.add_argument("--meta", type=existing_file, required=True, help="JSON: intrinsics, T_base_cam")
    parser.add_argument(
        "--model", type=model_source, default=None, help="a model: its heightmap grid, and top actions drawn"
    )
    parser.add_argument("--overlay", type=Path, default=None, help="PNG of the checks on the colour image")
    parser.add_argument("--propose-pose", type=Path, default=None, help="JSON for a bring-up T_base_cam")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Check the frame; 0 when it is fit to use, 1 when something must be fixed."""
    import numpy as np

    from adqn.perception.frame_check import check_frame, proposed_pose
    from adqn.perception.frame_files import FrameFileError, read_frame
    from adqn.perception.grid import HeightmapSpec

    try:
        frame = read_frame(args.color, args.depth, args.meta)
    except FrameFileError as err:
        raise UserError(str(err)) from err
    predictor = None
    spec = HeightmapSpec()
    if args.model is not None:
        from adqn.inference.predictor import Predictor

        predictor = Predictor(args.model)
        spec = predictor.spec
    check = check_frame(frame, spec)
    table = check.table
    print(f"depth: {check.valid_depth:.0%} of pixels valid, median {check.median_depth:.3f} m")
    if table is not None:
        print(
            f"table: z = {table.height:.3f} m (model: {spec.table_height:.3f} m), tilted "
            f"{table.tilt_deg:.1f} deg, {table.camera_distance:.3f} m from the camera, "
            f"{table.inliers:.0%} of the points on it"
        )
    print(f"workspace covered: {check.coverage:.0%}; object cells: {check.object_cells}")
    for problem in check.problems[1:]:
        print(f"also: {problem}")
    print(check.verdict())
    if args.overlay is not None:
        from adqn.viz import draw_overlay, write_png

        actions = [] if predictor is None else predictor.predict([frame], top_k=5).actions
        write_png(args.overlay, draw_overlay(frame, spec, check, actions))
        print(f"wrote {args.overlay}")
    if args.propose_pose is not None:
        if table is None:
            raise UserError("no table plane was found, so no pose can be proposed from it")
        pose = proposed_pose(frame, spec, table)
        note = "bring-up estimate from a table fit: NOT a calibration; calibrate with `adqn calibrate`"
        args.propose_pose.write_text(
            json.dumps({"T_base_cam": np.round(pose, 6).tolist(), "note": note}, indent=2) + "\n"
        )
        print(f"wrote {args.propose_pose} ({note})")
    return 0 if check.ok else 1
