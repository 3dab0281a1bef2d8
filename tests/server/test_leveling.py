"""A server that levels each view on its table before fusion (``adqn serve --level-table``): frames of the
simulated cell with a miscalibrated camera pose, over a real uvicorn socket."""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest

from adqn.cli.serve import FLAGS, build_settings
from adqn.client import encode_frames
from hardware.types import RGBDFrame
from server.runner import BackgroundServer
from tests.inference import tiny_model
from tests.perception.miscalibration import miscalibrated
from tests.server.cell_frames import render_scenes
from tests.server.conftest import serve

BOX = (0.585, 0.0, (0.06, 0.06, 0.05))


@pytest.fixture(scope="module")
def frames() -> list[RGBDFrame]:
    return render_scenes([[BOX]])[0]


@pytest.fixture(scope="module")
def leveling_server() -> Iterator[BackgroundServer]:
    running = serve(max_request_bytes=16 << 20, level_table=True)
    yield running
    running.stop()


def _post(server: BackgroundServer, frames: list[RGBDFrame]) -> dict[str, Any]:
    files, body = encode_frames(frames)
    body["top_k"] = 3
    with httpx.Client(base_url=server.base_url, timeout=60.0) as http:
        response = http.post("/v1/grasps", files=files, data={"meta": json.dumps(body)})
    assert response.status_code == 200, response.text
    return dict(response.json())


def test_the_answer_reports_each_views_correction(
    leveling_server: BackgroundServer, frames: list[RGBDFrame]
) -> None:
    overhead, oblique = frames
    body = _post(leveling_server, [miscalibrated(overhead, tilt_deg=1.0, height_mm=5.0), oblique])
    first, second = (view["leveling"] for view in body["views"])
    assert first["applied"] and first["reason"].startswith("leveled")
    assert first["tilt_deg"] == pytest.approx(1.0, abs=0.05)
    assert first["height_mm"] == pytest.approx(-5.0, abs=0.5)
    assert second["applied"] and second["tilt_deg"] < 0.05 and abs(second["height_mm"]) < 0.5
    assert not any("leveled" in warning for warning in body["warnings"]), body["warnings"]


def test_leveled_answers_match_the_true_poses(
    leveling_server: BackgroundServer, camera_server: BackgroundServer, frames: list[RGBDFrame]
) -> None:
    overhead, oblique = frames
    believed = [miscalibrated(overhead, tilt_deg=1.0, height_mm=5.0), oblique]
    truth = _post(camera_server, frames)
    leveled = _post(leveling_server, believed)
    unleveled = _post(camera_server, believed)
    assert leveled["actions"][0]["pixel"] == truth["actions"][0]["pixel"]
    position, true_position = (np.array(a["actions"][0]["pose"]["position"]) for a in (leveled, truth))
    assert np.abs(position - true_position).max() < 0.002
    # Without leveling the same views give other heightmaps: the answer moves or its scores change.
    assert unleveled["actions"] != truth["actions"]
    assert all("leveling" not in view for view in unleveled["views"])  # that server does not level


def test_a_view_past_the_limits_keeps_its_pose_and_says_why(
    leveling_server: BackgroundServer, frames: list[RGBDFrame]
) -> None:
    overhead, oblique = frames
    body = _post(leveling_server, [miscalibrated(overhead, tilt_deg=8.0, height_mm=0.0), oblique])
    first = body["views"][0]["leveling"]
    assert not first["applied"] and "tilted 8.0" in first["reason"]
    assert first["tilt_deg"] == pytest.approx(8.0, abs=0.1)
    assert any(w.startswith("view 0 (view0): not leveled on the table, kept:") for w in body["warnings"]), (
        body["warnings"]
    )
    assert body["views"][1]["leveling"]["applied"]


def test_adqn_serve_level_table_turns_it_on(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ADQN_LEVEL_TABLE", raising=False)
    args = argparse.Namespace(**dict.fromkeys(FLAGS), func=None)
    args.model = tiny_model()
    assert build_settings(args).level_table is False  # off by default
    args.level_table = True
    assert build_settings(args).level_table is True
    args.level_table = None
    monkeypatch.setenv("ADQN_LEVEL_TABLE", "1")
    assert build_settings(args).level_table is True
