"""A bounded load test on loopback: 8 clients for 5 s see only 200s, or 503s once the server is full."""

from __future__ import annotations

from adqn.client import measure_load
from hardware.types import RGBDFrame
from server.runner import BackgroundServer


def test_eight_clients_get_no_errors_but_503(server: BackgroundServer, scene: list[RGBDFrame]) -> None:
    report = measure_load(server.base_url, scene, clients=8, duration_s=5.0, top_k=5)
    print(report.summary())
    assert report.errors == []
    assert set(report.statuses) <= {200, 503}, report.statuses
    assert report.statuses.get(200, 0) > 0
    # 8 clients against max_in_flight = 4: the excess was refused, not queued.
    assert report.statuses.get(503, 0) > 0
    assert report.percentile(50) <= report.percentile(99)
