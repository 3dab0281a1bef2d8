"""A record folder (``adqn pick-loop --record DIR``) turned into ``DIR/run.rrd``, also one written before
runs were recorded live: each ``cycle_NNNN`` folder is logged in order, as the live recording logs it."""

from __future__ import annotations

import re
from pathlib import Path

from adqn.recording.cycle_data import read_cycle_data
from adqn.recording.run_log import RunLog
from adqn.recording.sdk import RRD_NAME

CYCLE_FOLDER = re.compile(r"cycle_(\d+)$")


def cycle_folders(root: Path) -> list[Path]:
    """The cycle folders of a record folder, in cycle order.

    Raises:
        FileNotFoundError: if ``root`` is not a folder or holds no cycle folder.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"no record folder at {root}")
    found = [(int(m.group(1)), p) for p in root.iterdir() if (m := CYCLE_FOLDER.match(p.name)) and p.is_dir()]
    if not found:
        raise FileNotFoundError(
            f"{root} holds no cycle_NNNN folder: it is not a folder written by `adqn pick-loop --record`"
        )
    return [path for _, path in sorted(found)]


def convert_record(root: Path, *, out: Path | None = None) -> Path:
    """Write the Rerun recording of a record folder; returns its path (``ROOT/run.rrd`` by default).

    Raises:
        FileNotFoundError: if ``root`` holds no recorded cycle.
        ViewerUnavailableError: if rerun-sdk is not installed.
    """
    folders = cycle_folders(root)
    path = Path(out) if out is not None else Path(root) / RRD_NAME
    with RunLog(path, name=f"pick-loop {Path(root).resolve().name}") as log:
        for folder in folders:
            log.log_cycle(read_cycle_data(folder))
    return path
