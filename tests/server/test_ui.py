"""The operator page's data: the decision ring, its pictures, the counters, and who may see them."""

from __future__ import annotations

from collections.abc import Iterator

import cv2
import httpx
import numpy as np
import pytest

from hardware.types import RGBDFrame
from server.decisions import DecisionRing
from server.runner import BackgroundServer
from tests.server.conftest import API_KEY, grasp_request, serve

STAGES = {"decode", "heightmap", "inference", "ranking", "checks", "encode", "total"}


@pytest.fixture(scope="module")
def small_ring_server() -> Iterator[BackgroundServer]:
    """A server that keeps only the last two decisions."""
    running = serve(ui_decisions=2)
    yield running
    running.stop()


def post_frames(http: httpx.Client, frames: list[RGBDFrame], count: int, **meta: object) -> list[dict]:
    answers = []
    for _ in range(count):
        files, data = grasp_request(frames, **meta)
        response = http.post("/v1/grasps", files=files, data=data)
        assert response.status_code == 200, response.text
        answers.append(response.json())
    return answers


def test_the_ring_keeps_the_newest_decisions_with_their_stages(
    small_ring_server: BackgroundServer, scene: list[RGBDFrame]
) -> None:
    with httpx.Client(base_url=small_ring_server.base_url, timeout=60.0) as http:
        before = http.get("/ui/state").json()
        answers = post_frames(http, scene, 3, top_k=4)
        state = http.get("/ui/state").json()
    assert state["recording"] == 2
    assert state["model_id"] == answers[0]["model"]["id"]
    decisions = state["decisions"]
    newest = max((d["id"] for d in before["decisions"]), default=0) + 3
    assert [d["id"] for d in decisions] == [newest, newest - 1]
    for decision, answer in zip(decisions, reversed(answers), strict=False):
        assert set(decision["timings"]) == STAGES
        assert decision["timings"]["total"] >= decision["timings"]["inference"] > 0
        assert [a["q"] for a in decision["actions"]] == pytest.approx([a["score"] for a in answer["actions"]])
        assert [a["pixel"] for a in decision["actions"]] == [a["pixel"] for a in answer["actions"]]
        assert decision["rotation"] == answer["actions"][0]["rotation"]
    counters = state["counters"]
    assert counters["requests"] == before["counters"]["requests"] + 3
    assert counters["p95_s"] >= counters["p50_s"] > 0


def test_a_decision_picture_is_a_png_and_gone_ones_are_404(
    small_ring_server: BackgroundServer, scene: list[RGBDFrame]
) -> None:
    with httpx.Client(base_url=small_ring_server.base_url, timeout=60.0) as http:
        post_frames(http, scene, 3)
        newest, older = http.get("/ui/state").json()["decisions"]
        picture = http.get(newest["picture"])
        again = http.get(newest["picture"])
        gone = http.get(f"/ui/decisions/{older['id'] - 1}.png")
    assert picture.status_code == 200 and picture.headers["content-type"] == "image/png"
    image = cv2.imdecode(np.frombuffer(picture.content, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None, "the picture does not decode as PNG"
    # Two rows of two panels, each at least MIN_PANEL_SIDE pixels wide.
    assert image.shape[0] >= 512 and image.shape[1] >= 512
    assert image.std() > 10, "the picture is blank"
    assert again.content == picture.content
    assert gone.status_code == 404
    assert "no longer kept" in gone.json()["detail"]


def test_counters_count_refused_grasp_requests(
    small_ring_server: BackgroundServer, scene: list[RGBDFrame]
) -> None:
    with httpx.Client(base_url=small_ring_server.base_url, timeout=60.0) as http:
        before = http.get("/ui/state").json()["counters"]
        files, data = grasp_request(scene, top_k=10_000)
        assert http.post("/v1/grasps", files=files, data=data).status_code == 422
        assert (
            http.post("/v1/grasps", content=b"x", headers={"Content-Type": "text/plain"}).status_code == 415
        )
        after = http.get("/ui/state").json()["counters"]
    assert after["requests"] == before["requests"] + 2
    assert after["errors_4xx"] == before["errors_4xx"] + 2
    assert after["errors_5xx"] == before["errors_5xx"]


def test_recording_off_keeps_no_decisions_but_still_counts(scene: list[RGBDFrame]) -> None:
    running = serve(ui_decisions=0)
    try:
        with httpx.Client(base_url=running.base_url, timeout=60.0) as http:
            post_frames(http, scene, 2)
            state = http.get("/ui/state").json()
            picture = http.get("/ui/decisions/1.png")
    finally:
        running.stop()
    assert state["recording"] == 0
    assert state["decisions"] == []
    assert state["counters"]["requests"] == 2
    assert state["counters"]["p50_s"] > 0
    assert picture.status_code == 404


def test_the_page_and_its_assets_load_nothing_from_elsewhere(server: BackgroundServer) -> None:
    with httpx.Client(base_url=server.base_url) as http:
        page, script, style = http.get("/ui"), http.get("/ui/page.js"), http.get("/ui/page.css")
        schema = http.get("/openapi.json").json()
    assert page.status_code == script.status_code == style.status_code == 200
    assert page.headers["content-type"].startswith("text/html")
    assert script.headers["content-type"].startswith("text/javascript")
    for response in (page, script, style):
        assert "http://" not in response.text and "https://" not in response.text
    policy = page.headers["content-security-policy"]
    assert "default-src 'none'" in policy and "script-src 'self'" in policy
    assert "<script>" not in page.text  # no inline script: the policy would block it
    assert not [path for path in schema["paths"] if path.startswith("/ui")]


def test_keyed_server_needs_the_key_for_the_page_data(
    keyed_server: BackgroundServer, scene: list[RGBDFrame]
) -> None:
    with httpx.Client(base_url=keyed_server.base_url, timeout=60.0) as http:
        files, data = grasp_request(scene)
        keyed = {"X-API-Key": API_KEY}
        assert http.post("/v1/grasps", files=files, data=data, headers=keyed).status_code == 200
        decision = http.get("/ui/state", headers=keyed).json()["decisions"][0]
        for path in ("/ui/state", decision["picture"]):
            for headers in ({}, {"X-API-Key": "wrong-key-0123456789"}):
                refused = http.get(path, headers=headers)
                assert refused.status_code == 401, path
                assert "API key" in refused.json()["detail"]
            assert http.get(path, headers=keyed).status_code == 200
        # The shell holds no data and needs no key: its script asks for the key.
        assert http.get("/ui").status_code == 200


def test_off_loopback_the_page_answers_only_allowed_host_names() -> None:
    running = serve(host="0.0.0.0", api_key=API_KEY, allowed_hosts=["cell-7.local"])
    try:
        with httpx.Client(base_url=running.base_url) as http:
            for path in ("/ui", "/ui/page.js", "/ui/state"):
                refused = http.get(path, headers={"Host": "attacker.example", "X-API-Key": API_KEY})
                assert refused.status_code == 400, path
                assert "does not answer to the Host" in refused.json()["detail"]
            allowed = http.get("/ui/state", headers={"Host": "cell-7.local", "X-API-Key": API_KEY})
    finally:
        running.stop()
    assert allowed.status_code == 200
    assert allowed.json()["decisions"] == []


def test_a_negative_ring_size_is_refused() -> None:
    with pytest.raises(ValueError, match="0 \\(off\\) or more"):
        DecisionRing(-1)
