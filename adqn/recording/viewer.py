"""Opening a recording in the Rerun viewer, or saying how to where none can be started."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from adqn.recording.sdk import INSTALL_HINT


def rerun_executable() -> Path | None:
    """The ``rerun`` command (rerun-sdk installs it beside this Python, which may not be on PATH)."""
    found = shutil.which("rerun")
    if found is not None:
        return Path(found)
    beside = Path(sys.executable).parent / "rerun"
    return beside if beside.is_file() else None


def open_in_viewer(rrd: Path, *, display: bool) -> str:
    """Start the Rerun viewer on ``rrd`` (detached) if this machine can show one; what was done, in words.

    Args:
        rrd: the recording.
        display: whether a graphical display is available (the caller knows its environment).
    """
    executable = rerun_executable()
    how = f"open it with `rerun {rrd}`"
    if executable is None:
        return f"no `rerun` command here ({INSTALL_HINT}): {how} where rerun-sdk is installed"
    if not display:
        return f"no display to show the viewer on: {how} on a machine with one"
    subprocess.Popen(  # the viewer outlives this command
        [str(executable), str(rrd)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    return f"opened {rrd} in the Rerun viewer"
