"""HTTP client of the grasp server, for cell controllers and the pick loop.

Frames go out losslessly (colour PNG, depth .npy float32 metres) and ranked actions come back as
:class:`adqn.actions.Action`, the same objects the in-process predictor returns.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Literal

import httpx
import numpy as np

from adqn.actions import Action, Primitive
from adqn.perception.grid import HeightmapSpec
from adqn.wire import FilePart as FilePart
from adqn.wire import action_from_json as action_from_json
from adqn.wire import encode_frames as encode_frames
from adqn.wire import image_pixels, view_fields
from adqn.wire import view_meta as view_meta
from hardware.types import RGBDFrame


class ServerUnavailableError(ConnectionError):
    """The server could not be reached, or stayed overloaded, through every retry."""


class ModelChangedError(RuntimeError):
    """The server answered with another model than the one this client started with.

    Raised on that answer and on every later one: a cell must not act on grasps of a model it did not
    choose. Make a new client (or agent) once the change is understood.
    """


# The headers every answer of the server carries once its model is loaded.
MODEL_SHA256_HEADER = "X-Model-Sha256"
MODEL_ID_HEADER = "X-Model-Id"


class GraspRequestError(ValueError):
    """The server refused the request (4xx); ``detail`` says what to fix."""

    def __init__(self, status: int, detail: str) -> None:
        super().__init__(f"the grasp server answered {status}: {detail}")
        self.status = status
        self.detail = detail


@dataclass(frozen=True)
class GraspResponse:
    """The server's answer, parsed back into project types.

    Attributes:
        model_id: name and short sha of the model that answered.
        model_sha256: full sha256 of its ONNX file.
        actions: ranked best first.
        timings: seconds per stage (decode, heightmap, inference, ranking, total) on the server.
        heightmap_spec: the grid the actions' pixels refer to.
        coverage: fraction of the workspace heightmap the views observed.
        warnings: what may make the actions wrong (empty when the server found nothing).
        image_pixels: per action, its (u, v) in each view's colour image, None where it lies behind the
            camera.
        views: how the server used each view (its ``camera``, ``pose_from``, ``depth_scale``, ``roi``).
    """

    model_id: str
    model_sha256: str
    actions: list[Action]
    timings: dict[str, float]
    heightmap_spec: HeightmapSpec
    coverage: float = 1.0
    warnings: list[str] = field(default_factory=list)
    image_pixels: list[list[tuple[float, float] | None]] = field(default_factory=list)
    views: list[dict[str, Any]] = field(default_factory=list)


class GraspClient:
    """Talks to one grasp server; retries connection errors and 503 with exponential backoff.

    The model that answers first (or ``model_sha256``, when given) is the model of this client: every
    answer's ``X-Model-Sha256`` header is checked against it, and a different one raises
    :class:`ModelChangedError`.
    """

    def __init__(
        self,
        base_url: str,
        *,
        api_key: str | None = None,
        timeout: float = 30.0,
        retries: int = 3,
        backoff: float = 0.2,
        max_backoff: float = 5.0,
        model_sha256: str | None = None,
    ) -> None:
        """Create a client.

        Args:
            base_url: e.g. ``http://127.0.0.1:8000``.
            api_key: sent as X-API-Key when given.
            timeout: seconds per attempt.
            retries: further attempts after the first fails with a connection error or 503.
            backoff: delay before the first retry; it doubles each time (a 503's Retry-After, if longer,
                wins), capped at ``max_backoff``.
            max_backoff: the longest delay between attempts.
            model_sha256: the model the server must be serving; None: whichever answers first.
        """
        if retries < 0 or backoff < 0 or timeout <= 0:
            raise ValueError("retries and backoff must be >= 0 and timeout > 0")
        headers = {"X-API-Key": api_key} if api_key else {}
        self._http = httpx.Client(base_url=base_url, headers=headers, timeout=timeout)
        self.retries = retries
        self.backoff = backoff
        self.max_backoff = max_backoff
        self._model_sha256 = model_sha256
        self._changed: str | None = None

    @property
    def model_sha256(self) -> str | None:
        """The sha256 of the model this client accepts answers from (None until the first answer)."""
        return self._model_sha256

    def grasps(
        self,
        frames: Sequence[RGBDFrame],
        *,
        top_k: int = 10,
        primitives: Sequence[str | Primitive] | None = None,
        min_score: float | None = None,
        cameras: Sequence[str | None] | None = None,
        rois: Sequence[Sequence[tuple[float, float]] | None] | None = None,
    ) -> GraspResponse:
        """Ranked actions for the scene seen by ``frames`` (``primitives`` None: those the model was
        trained for, as the server says).

        Args:
            frames: one per camera.
            top_k: how many actions to return.
            primitives: which to rank.
            min_score: drop actions scoring below this.
            cameras: per frame, the name of a camera calibrated on the server (its pose then comes from
                the server's calibration, not from the frame), or None to send the frame's T_base_cam.
            rois: per frame, a polygon of (u, v) colour-image pixels to keep, or None to keep all.

        Raises:
            GraspRequestError: if the server refuses the input.
            ServerUnavailableError: if every attempt failed to connect or got 503.
        """
        body = self._request(
            "/v1/grasps",
            frames,
            top_k=top_k,
            primitives=primitives,
            min_score=min_score,
            views=view_fields(len(frames), cameras, rois),
        ).json()
        self._check_model(str(body["model"]["sha256"]), str(body["model"]["id"]))
        return GraspResponse(
            model_id=body["model"]["id"],
            model_sha256=body["model"]["sha256"],
            actions=[action_from_json(a) for a in body["actions"]],
            timings={k: float(v) for k, v in body["timings"].items()},
            heightmap_spec=HeightmapSpec.model_validate(
                {k: v for k, v in body["heightmap_spec"].items() if k not in ("rows", "cols")}
            ),
            coverage=float(body.get("coverage", 1.0)),
            warnings=[str(line) for line in body.get("warnings", [])],
            image_pixels=[image_pixels(a) for a in body["actions"]],
            views=[dict(view) for view in body.get("views", [])],
        )

    def visualize(
        self,
        frames: Sequence[RGBDFrame],
        *,
        top_k: int = 10,
        cameras: Sequence[str | None] | None = None,
        rois: Sequence[Sequence[tuple[float, float]] | None] | None = None,
        on: Literal["heightmap", "camera"] = "heightmap",
        view: int = 0,
    ) -> bytes:
        """PNG of the top actions for ``frames`` (``cameras``, ``rois`` as for :meth:`grasps`).

        ``on="heightmap"``: the heightmaps and Q maps with the actions drawn on them; ``on="camera"``: the
        actions drawn on view ``view``'s colour image, where an operator recognises the scene.
        """
        views = view_fields(len(frames), cameras, rois)
        params: dict[str, str | int] = {"on": on, "view": view}
        return self._request(
            "/v1/grasps/visualize", frames, top_k=top_k, primitives=None, views=views, params=params
        ).content

    def model_card(self) -> dict[str, Any]:
        """The served model's card."""
        return dict(self._send(lambda: self._http.get("/v1/model")).json())

    def ready(self) -> bool:
        """Whether the server answers /readyz with 200 (no retries)."""
        try:
            return self._http.get("/readyz").status_code == 200
        except httpx.TransportError:
            return False

    def close(self) -> None:
        """Close the connection pool."""
        self._http.close()

    def __enter__(self) -> GraspClient:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def _request(
        self,
        path: str,
        frames: Sequence[RGBDFrame],
        *,
        top_k: int,
        primitives: Sequence[str | Primitive] | None,
        min_score: float | None = None,
        views: Sequence[dict[str, Any]] | None = None,
        params: dict[str, str | int] | None = None,
    ) -> httpx.Response:
        files, meta = encode_frames(frames)
        for view, extra in zip(meta["views"], views or [], strict=False):
            if "camera" in extra:
                del view["T_base_cam"]
            view.update(extra)
        meta.update(top_k=top_k, min_score=min_score)
        if primitives is not None:
            meta["primitives"] = [Primitive(p).value for p in primitives]
        data = {"meta": json.dumps(meta)}
        return self._send(lambda: self._http.post(path, files=files, data=data, params=params))

    def _check_model(self, sha256: str | None, model_id: str | None) -> None:
        """Pin the first model seen; raise if a later answer comes from another one."""
        if self._changed is not None:
            raise ModelChangedError(self._changed)
        if not sha256:
            return  # the server has not loaded a model yet (503 while starting)
        if self._model_sha256 is None:
            self._model_sha256 = sha256
        elif sha256 != self._model_sha256:
            self._changed = (
                f"the grasp server {self._http.base_url} now serves model {model_id or sha256[:12]} "
                f"(sha256 {sha256[:12]}...), not the model this client started with (sha256 "
                f"{self._model_sha256[:12]}...): the model changed under it; stopping. Check which model "
                "the cell should run, then connect again"
            )
            raise ModelChangedError(self._changed)

    def _send(self, call: Any) -> httpx.Response:
        problem = "no attempt made"
        for attempt in range(self.retries + 1):
            delay = min(self.backoff * 2**attempt, self.max_backoff)
            try:
                response: httpx.Response = call()
            except httpx.TransportError as error:
                problem = f"{type(error).__name__}: {error}"
            else:
                headers = response.headers
                self._check_model(headers.get(MODEL_SHA256_HEADER), headers.get(MODEL_ID_HEADER))
                if response.status_code < 400:
                    return response
                if response.status_code != 503:
                    raise GraspRequestError(response.status_code, _detail(response))
                problem = f"503: {_detail(response)}"
                retry_after = response.headers.get("Retry-After", "")
                if retry_after.isdigit():
                    delay = min(max(delay, float(retry_after)), self.max_backoff)
            if attempt < self.retries:
                time.sleep(delay)
        raise ServerUnavailableError(
            f"grasp server {self._http.base_url} unavailable after {self.retries + 1} attempt(s); "
            f"last: {problem}"
        )


def _detail(response: httpx.Response) -> str:
    try:
        return str(response.json().get("detail", response.text))
    except ValueError:
        return response.text[:500]


@dataclass(frozen=True)
class LoadReport:
    """What a load test saw: answers by status code, transport errors and latencies of the 200s."""

    statuses: dict[int, int]
    errors: list[str]
    latencies_s: list[float]
    duration_s: float
    clients: int

    @property
    def requests(self) -> int:
        """Requests answered (any status) or failed."""
        return sum(self.statuses.values()) + len(self.errors)

    def percentile(self, q: float) -> float:
        """Latency percentile (seconds) of the successful requests; NaN when none succeeded."""
        return float(np.percentile(self.latencies_s, q)) if self.latencies_s else float("nan")

    @property
    def throughput(self) -> float:
        """Successful requests per second."""
        return len(self.latencies_s) / self.duration_s

    def summary(self) -> str:
        """One line for logs and benchmark output."""
        return (
            f"{self.clients} clients, {self.duration_s:.1f} s: {self.requests} requests, "
            f"statuses {self.statuses}, "
            f"{len(self.errors)} errors; p50 {self.percentile(50) * 1e3:.1f} ms, "
            f"p99 {self.percentile(99) * 1e3:.1f} ms, {self.throughput:.1f} req/s"
        )


def measure_load(
    base_url: str,
    frames: Sequence[RGBDFrame],
    *,
    clients: int = 8,
    duration_s: float = 20.0,
    api_key: str | None = None,
    top_k: int = 10,
) -> LoadReport:
    """Hit /v1/grasps from ``clients`` threads for ``duration_s`` seconds, with no retries.

    A client that gets 503 waits the Retry-After delay (at least 10 ms) before its next request.
    """
    files, meta = encode_frames(frames)
    meta.update(top_k=top_k)
    data = {"meta": json.dumps(meta)}
    headers = {"X-API-Key": api_key} if api_key else {}
    lock = threading.Lock()
    statuses: dict[int, int] = {}
    errors: list[str] = []
    latencies: list[float] = []
    start = time.perf_counter()
    deadline = start + duration_s

    def worker() -> None:
        with httpx.Client(base_url=base_url, headers=headers, timeout=60.0) as http:
            while time.perf_counter() < deadline:
                sent = time.perf_counter()
                try:
                    response = http.post("/v1/grasps", files=files, data=data)
                except httpx.TransportError as error:
                    with lock:
                        errors.append(f"{type(error).__name__}: {error}")
                    continue
                elapsed = time.perf_counter() - sent
                with lock:
                    statuses[response.status_code] = statuses.get(response.status_code, 0) + 1
                    if response.status_code == 200:
                        latencies.append(elapsed)
                if response.status_code == 503:
                    retry_after = response.headers.get("Retry-After", "0")
                    time.sleep(max(float(retry_after) if retry_after.isdigit() else 0.0, 0.01))

    threads = [threading.Thread(target=worker, daemon=True) for _ in range(clients)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    elapsed = time.perf_counter() - start
    return LoadReport(dict(sorted(statuses.items())), errors, latencies, elapsed, clients)
