"""GET /ui: the operator page, showing the last decisions the server made and its running counters.

The page itself (HTML, style, script) holds no data; what it shows comes from ``/ui/state`` and
``/ui/decisions/{id}.png``, which need the API key like every API route. Off loopback the Host allow-list
guards all of them (:class:`server.guards.PublicBindGuard`). The pictures are drawn on a thread of their
own when the page asks, never on a grasp request's path. The routes are not part of the API's schema.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import anyio
from fastapi import APIRouter, HTTPException
from fastapi.responses import Response

from server.admission import ADMITTED_PATHS, ApiKeyDep
from server.decision_picture import decision_png
from server.decisions import Decision, DecisionsDep
from server.deps import MetricsDep, PredictorDep
from server.metrics import ServerMetrics
from server.ui_page import CONTENT_SECURITY_POLICY, PAGE_CSS, PAGE_HTML, PAGE_JS

# Actions listed and drawn per decision: more than this crowds a 32 x 32 or 224 x 224 heightmap.
SHOWN_ACTIONS = 10
PAGE_HEADERS = {
    "Content-Security-Policy": CONTENT_SECURITY_POLICY,
    "X-Content-Type-Options": "nosniff",
    "Cache-Control": "no-store",
}

router = APIRouter(prefix="/ui", tags=["operator page"], include_in_schema=False)


@router.get("")
async def page() -> Response:
    """The operator page (a shell; its script fetches the data)."""
    return Response(PAGE_HTML, media_type="text/html; charset=utf-8", headers=PAGE_HEADERS)


@router.get("/page.js")
async def script() -> Response:
    """The page's script."""
    return Response(PAGE_JS, media_type="text/javascript; charset=utf-8", headers=PAGE_HEADERS)


@router.get("/page.css")
async def style() -> Response:
    """The page's style sheet."""
    return Response(PAGE_CSS, media_type="text/css; charset=utf-8", headers=PAGE_HEADERS)


@router.get("/state", dependencies=[ApiKeyDep])
async def state(predictor: PredictorDep, decisions: DecisionsDep, metrics: MetricsDep) -> dict[str, Any]:
    """The model id, running counters of the grasp routes and the kept decisions, newest first."""
    p50, p95 = decisions.latency_percentiles()
    return {
        "model_id": predictor.card.model_id,
        "recording": decisions.size,
        "counters": {**grasp_counts(metrics), "p50_s": p50, "p95_s": p95},
        "decisions": [decision_summary(d) for d in decisions.latest()],
    }


@router.get("/decisions/{decision_id}.png", dependencies=[ApiKeyDep])
async def picture(decision_id: int, decisions: DecisionsDep) -> Response:
    """A kept decision's heightmaps, chosen-rotation Q maps and top actions as a PNG.

    Raises:
        HTTPException: 404 when the decision has left the ring (or never was in it).
    """
    decision = decisions.get(decision_id)
    if decision is None:
        raise HTTPException(404, f"decision {decision_id} is no longer kept: the page shows the newest ones")
    png = await anyio.to_thread.run_sync(partial(decision_png, decision, top_n=SHOWN_ACTIONS))
    return Response(png, media_type="image/png", headers={"Cache-Control": "private, max-age=3600"})


def decision_summary(decision: Decision) -> dict[str, Any]:
    """What the page lists of a decision beside its picture."""
    return {
        "id": decision.id,
        "stamp": decision.stamp,
        "model_id": decision.model_id,
        "rotation": decision.rotation,
        "timings": decision.timings,
        "picture": f"/ui/decisions/{decision.id}.png",
        "actions": [
            {
                "rank": rank,
                "primitive": action.primitive.value,
                "q": float(action.score),
                "rotation": int(action.rotation),
                "pixel": [int(action.row), int(action.col)],
            }
            for rank, action in enumerate(decision.actions[:SHOWN_ACTIONS])
        ],
    }


def grasp_counts(metrics: ServerMetrics) -> dict[str, int]:
    """Requests to the grasp routes since start, and how many got a 4xx or 5xx answer."""
    counts = {"requests": 0, "errors_4xx": 0, "errors_5xx": 0}
    for family in metrics.requests.collect():
        for sample in family.samples:
            if not sample.name.endswith("_total") or sample.labels["route"] not in ADMITTED_PATHS:
                continue
            value = int(sample.value)
            counts["requests"] += value
            status = sample.labels["status"]
            if status.startswith("4"):
                counts["errors_4xx"] += value
            elif status.startswith("5"):
                counts["errors_5xx"] += value
    return counts
