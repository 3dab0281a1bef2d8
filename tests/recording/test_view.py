"""`adqn view` and recording without rerun-sdk: folders stay complete, one line says what to install."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from adqn.cli.main import main
from adqn.recording.sdk import RRD_NAME


def hide_rerun(monkeypatch: pytest.MonkeyPatch) -> None:
    """As if rerun-sdk were not installed: importing it fails."""
    monkeypatch.setitem(sys.modules, "rerun", None)


@pytest.fixture(scope="module")
def without_rerun(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-action pick loop recorded where rerun-sdk is missing."""
    record = tmp_path_factory.mktemp("plain") / "record"
    with pytest.MonkeyPatch.context() as patch:
        hide_rerun(patch)
        argv = ["pick-loop", "--objects", "3", "--seed", "2", "--agent", "heuristic", "--max-actions", "1"]
        assert main([*argv, "--record", str(record), "--quiet"]) == 0
    return record


def test_without_rerun_the_record_folder_is_complete_and_view_converts_it_later(
    without_rerun: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert not (without_rerun / RRD_NAME).exists()
    with np.load(without_rerun / "cycle_0000" / "joints.npz") as joints:
        assert joints["positions"].shape[1] == 7 and np.all(np.diff(joints["times"]) >= 0)
    capsys.readouterr()
    assert main(["view", str(without_rerun), "--no-viewer"]) == 0
    assert (
        capsys.readouterr().out.splitlines()[0]
        == f"converted {without_rerun} into {without_rerun / RRD_NAME}"
    )
    entities = RrdReader(without_rerun / RRD_NAME).stream().collect().schema().entity_paths()
    assert {"/arm/joints", "/base/action", "/base/cameras/overhead/color", "/timeline/phase"} <= set(entities)


def test_view_says_how_to_open_a_recording_where_no_viewer_can_start(
    without_rerun: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(without_rerun)]) == 0
    said = capsys.readouterr().out.strip().splitlines()[-1]
    assert f"`rerun {without_rerun / RRD_NAME}`" in said and "no display" in said


def test_view_without_rerun_and_on_a_bad_path_is_one_line_and_exit_2(
    without_rerun: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["view", str(tmp_path / "nothing")]) == 2
    assert (
        capsys.readouterr().err.strip()
        == f"adqn view: error: no such record folder or .rrd file: {tmp_path / 'nothing'}"
    )
    assert main(["view", str(tmp_path)]) == 2  # a folder, but not a record folder
    assert "holds no cycle_NNNN folder" in capsys.readouterr().err
    hide_rerun(monkeypatch)
    assert main(["view", str(without_rerun)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'adqn[view]'" in err[0]
