"""Prometheus metrics of one app, in its own registry so several apps in one process never clash."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from starlette.types import ASGIApp, Message, Receive, Scope, Send

# Request latency buckets from a fast health check up to a slow multi-view CPU inference.
LATENCY_BUCKETS = (0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)
UNMATCHED_ROUTE = "unmatched"
CLIENT_CLOSED = 499


@dataclass
class ServerMetrics:
    """The metrics one server exports at /metrics."""

    registry: CollectorRegistry = field(default_factory=CollectorRegistry)

    def __post_init__(self) -> None:
        self.requests = Counter(
            "adqn_http_requests",
            "HTTP requests by route template, method and status code",
            ["route", "method", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "adqn_http_request_duration_seconds",
            "HTTP request latency by route template, method and status code",
            ["route", "method", "status"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.in_flight = Gauge(
            "adqn_http_requests_in_flight", "Grasp requests being served or waiting", registry=self.registry
        )
        self.rejected = Counter(
            "adqn_http_requests_rejected_overload",
            "Grasp requests refused with 503 because too many were in flight",
            registry=self.registry,
        )
        self.stage = Histogram(
            "adqn_stage_duration_seconds",
            "Time per request spent in each stage: decode, heightmap, inference, ranking",
            ["stage"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )

    def observe_stages(self, timings: dict[str, float]) -> None:
        """Record one request's stage timings (seconds)."""
        for stage, seconds in timings.items():
            self.stage.labels(stage=stage).observe(seconds)

    def render(self) -> bytes:
        """The registry in the Prometheus text format."""
        return generate_latest(self.registry)


class MetricsMiddleware:
    """Counts every request and its latency by the route template it matched (never the raw path)."""

    def __init__(self, app: ASGIApp, *, metrics: ServerMetrics, known_paths: frozenset[str]) -> None:
        self.app = app
        self.metrics = metrics
        # Requests refused before routing (413, 415, 503) have no matched route; their path is used when
        # it is one of these (the API has no path parameters, so a path is its own template).
        self.known_paths = known_paths

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        # Stays 499 (nginx's "client closed request") when no response was sent at all.
        status = CLIENT_CLOSED

        async def send_and_record(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_and_record)
        except Exception:
            status = 500
            raise
        finally:
            template = getattr(scope.get("route"), "path", None)
            if template is None:
                # Raw unknown paths would give every probe of a random URL its own time series.
                template = scope["path"] if scope["path"] in self.known_paths else UNMATCHED_ROUTE
            labels = {"route": template, "method": scope["method"], "status": str(status)}
            self.metrics.requests.labels(**labels).inc()
            self.metrics.latency.labels(**labels).observe(time.perf_counter() - start)
