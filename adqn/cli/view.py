"""`adqn view`: a recorded run in the Rerun viewer; an older record folder is converted to run.rrd first."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from adqn.cli.main import UserError


def register(subparsers: Any) -> None:
    """Add the ``view`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "view",
        help="open a recorded run (adqn pick-loop --record DIR) in the Rerun viewer",
        description="Open DIR/run.rrd in the Rerun viewer: every cycle's camera images, heightmaps, Q maps "
        "of the chosen rotation, the chosen action as a gripper pose in the base frame, the arm's joint "
        "states and the phase timeline. A record folder without run.rrd (written without rerun-sdk, or "
        "before recordings were written live) is converted first. Where no viewer can be started (no "
        "display), it prints the command to run elsewhere. Needs rerun-sdk: pip install 'adqn[view]'.",
    )
    parser.add_argument("record", type=Path, help="a record folder, or an .rrd file")
    parser.add_argument(
        "--convert", action="store_true", help="rebuild run.rrd from the cycle folders even if it exists"
    )
    parser.add_argument("--no-viewer", action="store_true", help="only convert; do not start a viewer")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Convert if needed, then open the recording or say how to."""
    from adqn.recording.convert import convert_record
    from adqn.recording.sdk import RRD_NAME, ViewerUnavailableError, import_rerun
    from adqn.recording.viewer import open_in_viewer

    path: Path = args.record
    if not path.exists():
        raise UserError(f"no such record folder or .rrd file: {path}")
    try:
        import_rerun()
        rrd = path
        if path.is_dir():
            rrd = path / RRD_NAME
            if args.convert or not rrd.is_file():
                convert_record(path, out=rrd)
                print(f"converted {path} into {rrd}")
        elif args.convert:
            raise UserError("--convert needs a record folder, not an .rrd file")
    except ViewerUnavailableError as err:
        raise UserError(str(err)) from err
    if args.no_viewer:
        print(f"recording: {rrd}")
        return 0
    display = sys.platform in ("darwin", "win32") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    print(open_in_viewer(rrd, display=display))
    return 0
