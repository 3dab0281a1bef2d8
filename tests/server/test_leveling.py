"""A server that levels each view on its table before fusion (``adqn serve --level-table``): frames of the
simulated cell with a miscalibrated camera pose, over a real uvicorn socket."""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest

from adqn.cli.serve import FLAGS, build_settings
from adqn.client import encode_frames
from adqn.perception import frame_check
from adqn.perception.frame_check import check_frame
from adqn.perception.leveling import level_frames
from hardware.planes import fit_plane
from hardware.types import RGBDFrame
from server.runner import BackgroundServer
from server.trust import frame_problems
from tests.inference import TINY_SPEC, tiny_model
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


def test_each_views_table_is_fitted_once_a_request(
    leveling_server: BackgroundServer, frames: list[RGBDFrame], monkeypatch: pytest.MonkeyPatch
) -> None:
    # Leveling and the frame checks both need a view's table plane: leveling's fit serves the checks.
    fits: list[int] = []

    def counted(points: Any, **kwargs: Any) -> Any:
        fits.append(len(points))
        return fit_plane(points, **kwargs)

    monkeypatch.setattr(frame_check, "fit_plane", counted)
    overhead, oblique = frames
    body = _post(leveling_server, [miscalibrated(overhead, tilt_deg=8.0, height_mm=0.0), oblique])
    assert len(fits) == 2, fits  # one per view, though both views were leveled and checked
    # The checks still ran, on that fit: the view left tilted is named by them as well as by leveling.
    assert any("view 0 (view0): the table is tilted 8." in w for w in body["warnings"]), body["warnings"]
    fits.clear()
    files, meta = encode_frames(frames)
    with httpx.Client(base_url=leveling_server.base_url, timeout=60.0) as http:
        response = http.post(
            "/v1/grasps/visualize",
            params={"on": "camera", "view": 1},
            files=files,
            data={"meta": json.dumps(meta)},
        )
    assert response.status_code == 200, response.text
    assert len(fits) == 2, fits  # the drawn view's verdict is checked on leveling's fit too


def test_the_checks_on_levelings_fit_find_what_they_find_on_their_own(frames: list[RGBDFrame]) -> None:
    overhead, oblique = frames
    # The oblique view cut to a region of interest, its depth outside dropped as the server drops it.
    keep = np.zeros(oblique.depth.shape, dtype=bool)
    keep[100:400, 150:500] = True
    cut = dataclasses.replace(oblique, depth=np.where(keep, oblique.depth, np.float32(0.0)))
    # Kept at their believed poses (tilted, raised past the limits), so the checks have numbers to give.
    believed = [
        miscalibrated(overhead, tilt_deg=8.0, height_mm=0.0),
        miscalibrated(cut, tilt_deg=0.0, height_mm=30.0),
    ]
    leveled = level_frames(believed, TINY_SPEC, on=True)
    assert not any(view.applied for view in leveled.views)
    # The same frames unleveled: no fits to use, so the checks fit each view's table themselves.
    as_given = level_frames(leveled.frames, TINY_SPEC, on=False)
    on_their_own = frame_problems(as_given, TINY_SPEC, [None, keep])
    assert len(on_their_own) >= 2 and "tilted 8." in on_their_own[0] and "z = " in on_their_own[1]
    assert frame_problems(leveled, TINY_SPEC, [None, keep]) == on_their_own
    for frame, fitted in zip(leveled.frames, leveled.fitted(), strict=True):
        given, own = check_frame(frame, TINY_SPEC, fitted=fitted).table, check_frame(frame, TINY_SPEC).table
        assert given is not None and own is not None
        assert np.array_equal(given.normal, own.normal) and given.height == own.height
        assert (given.tilt_deg, given.inliers) == (own.tilt_deg, own.inliers)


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
