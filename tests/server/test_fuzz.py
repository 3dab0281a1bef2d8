"""Fuzzing the parts the OpenAPI schema cannot describe: meta JSON contents and image bytes.

Every answer must be a documented 2xx/4xx; a 200 must parse as a GraspResponse.
"""

from __future__ import annotations

import json
from typing import Any

import httpx
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adqn.client import encode_frames
from hardware.transforms import make_transform
from hardware.types import RGBDFrame
from server.runner import BackgroundServer
from server.schemas import ErrorResponse, GraspResponse
from tests.inference import box_scene

SCENE = box_scene(1)
FRAME = SCENE[0]
FILES, _ = encode_frames(SCENE)
ALLOWED = {200, 413, 415, 422}

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**70), 2**70),
    st.sampled_from([0, 1, -1, 1e-12, 1e300]),
)
nearly = st.floats(-0.01, 0.01)


@st.composite
def poses(draw: st.DrawFn) -> Any:
    kind = draw(st.sampled_from(["true", "perturbed", "random", "shape"]))
    if kind == "true":
        return FRAME.T_base_cam.tolist()
    if kind == "perturbed":
        noise = np.array(draw(st.lists(nearly, min_size=16, max_size=16))).reshape(4, 4)
        return (FRAME.T_base_cam + noise).tolist()
    if kind == "random":
        return draw(st.lists(st.lists(numbers, min_size=4, max_size=4), min_size=4, max_size=4))
    return draw(st.lists(st.lists(numbers, max_size=5), max_size=5))


@st.composite
def intrinsics(draw: st.DrawFn) -> Any:
    k = FRAME.intrinsics
    true = {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy}
    fields = draw(st.dictionaries(st.sampled_from(sorted(true)), numbers, max_size=3))
    return {**true, **fields} if draw(st.booleans()) else fields


@st.composite
def metas(draw: st.DrawFn) -> dict[str, Any]:
    meta: dict[str, Any] = {"intrinsics": draw(intrinsics()), "T_base_cam": draw(poses())}
    optional = {
        "depth_scale": numbers,
        "top_k": st.one_of(st.integers(-5, 200), numbers),
        "primitives": st.lists(st.sampled_from(["shift", "grasp", "poke", ""]), max_size=3),
        "min_score": st.one_of(st.none(), numbers),
        "T_base_flange": poses(),
    }
    for key, strategy in optional.items():
        if draw(st.booleans()):
            meta[key] = draw(strategy)
    if draw(st.integers(0, 4)) == 0:
        meta = {"views": [meta, meta][: draw(st.integers(0, 2))]}
    return meta


def _check(response: httpx.Response) -> None:
    assert response.status_code in ALLOWED, response.text
    if response.status_code == 200:
        GraspResponse.model_validate(response.json())
    else:
        ErrorResponse.model_validate(response.json())


def test_fuzzed_meta_never_breaks_the_server(server: BackgroundServer) -> None:
    with httpx.Client(base_url=server.base_url, timeout=30.0) as http:

        @given(meta=metas())
        @settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
        def post(meta: dict[str, Any]) -> None:
            text = json.dumps(meta)  # NaN and Infinity are written as JSON's common extensions
            _check(http.post("/v1/grasps", files=FILES, data={"meta": text}))

        post()


def test_fuzzed_image_bytes_never_break_the_server(server: BackgroundServer) -> None:
    _, meta = encode_frames(SCENE)
    data = {"meta": json.dumps(meta)}
    color, depth = FILES[0][1][1], FILES[1][1][1]
    with httpx.Client(base_url=server.base_url, timeout=30.0) as http:

        @given(
            which=st.sampled_from(["color", "depth"]),
            cut=st.integers(0, 4000),
            flips=st.lists(st.tuples(st.integers(0, 4000), st.integers(1, 255)), max_size=6),
        )
        @settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
        def post(which: str, cut: int, flips: list[tuple[int, int]]) -> None:
            blob = bytearray(color if which == "color" else depth)
            for position, value in flips:
                blob[position % len(blob)] ^= value
            blob = blob[: len(blob) - cut] if cut < len(blob) else blob
            parts = {"color": color, "depth": depth, which: bytes(blob)}
            files = [
                ("color", ("c.png", parts["color"], "application/octet-stream")),
                ("depth", ("d.npy", parts["depth"], "application/octet-stream")),
            ]
            _check(http.post("/v1/grasps", files=files, data=data))

        post()


def test_a_moved_camera_still_gets_a_valid_answer(server: BackgroundServer) -> None:
    # Sanity of the fuzz oracle: a valid pose slightly off the truth is served normally.
    moved = make_transform(FRAME.T_base_cam[:3, :3], FRAME.T_base_cam[:3, 3] + [0.005, -0.003, 0.0])
    frame = RGBDFrame(FRAME.color, FRAME.depth, FRAME.intrinsics, moved)
    files, meta = encode_frames([frame])
    with httpx.Client(base_url=server.base_url, timeout=30.0) as http:
        response = http.post("/v1/grasps", files=files, data={"meta": json.dumps(meta)})
    assert response.status_code == 200
    GraspResponse.model_validate(response.json())
