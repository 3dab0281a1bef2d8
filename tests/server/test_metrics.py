"""/metrics counts the requests made, by route and status, with latency and stage histograms."""

from __future__ import annotations

import httpx
from prometheus_client.parser import text_string_to_metric_families

from hardware.types import RGBDFrame
from server.app import create_app
from server.settings import ServerSettings
from tests.server.conftest import grasp_request


def _samples(http: httpx.Client) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    response = http.get("/metrics")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/plain")
    samples = {}
    for family in text_string_to_metric_families(response.text):
        for sample in family.samples:
            samples[(sample.name, tuple(sorted(sample.labels.items())))] = sample.value
    return samples


def _labels(route: str, status: int, method: str = "POST") -> tuple[tuple[str, str], ...]:
    return tuple(sorted({"route": route, "method": method, "status": str(status)}.items()))


def test_metrics_count_requests_by_route_and_status(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    before = _samples(http)
    files, data = grasp_request(scene, top_k=2)
    for _ in range(2):
        assert http.post("/v1/grasps", files=files, data=data).status_code == 200
    assert http.post("/v1/grasps", json={}).status_code == 415
    assert http.get("/no/such/path").status_code == 404
    after = _samples(http)

    def delta(name: str, labels: tuple[tuple[str, str], ...]) -> float:
        return after.get((name, labels), 0.0) - before.get((name, labels), 0.0)

    assert delta("adqn_http_requests_total", _labels("/v1/grasps", 200)) == 2
    assert delta("adqn_http_requests_total", _labels("/v1/grasps", 415)) == 1
    assert delta("adqn_http_requests_total", _labels("unmatched", 404, "GET")) == 1
    assert delta("adqn_http_request_duration_seconds_count", _labels("/v1/grasps", 200)) == 2
    assert delta("adqn_stage_duration_seconds_count", (("stage", "inference"),)) == 2
    assert delta("adqn_stage_duration_seconds_count", (("stage", "decode"),)) == 2
    assert after[("adqn_http_requests_in_flight", ())] == 0
    # The scrape before this one was counted too.
    assert delta("adqn_http_requests_total", _labels("/metrics", 200, "GET")) == 1


def test_each_app_has_its_own_registry(model_path) -> None:  # type: ignore[no-untyped-def]
    first = create_app(ServerSettings(model=model_path))
    second = create_app(ServerSettings(model=model_path))
    assert first.state.metrics.registry is not second.state.metrics.registry
