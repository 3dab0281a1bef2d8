"""`adqn sim render` output posted unchanged to a real `adqn serve` process gets ranked actions.

The files are read as bytes and sent as curl's ``-F color=@... -F depth=@... -F "meta=<..."`` would:
nothing is re-encoded on the way, so the test checks the file formats, not a conversion of them.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

from adqn.cli.main import main
from tests.inference import tiny_model

pytestmark = pytest.mark.slow
CAMERAS = ("overhead", "oblique", "wrist")
# The fixed cameras see the tiny model's workspace; the wrist camera at the arm's rest pose does not.
FIXED_CAMERAS = ("overhead", "oblique")
# Ctrl-C as at a terminal: a process started in the background of a non-interactive shell (nohup, CI
# runners) inherits SIGINT ignored, and uvicorn restores whatever handler it found after shutting down.
CLI = (
    "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "from adqn.cli.main import main; sys.exit(main(sys.argv[1:]))"
)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("render")
    scene = root / "scene.json"
    assert (
        main(["--log-level", "warning", "sim", "scene", "--seed", "2", "--objects", "5", "--out", str(scene)])
        == 0
    )
    assert main(["--log-level", "warning", "sim", "render", str(scene), "--out", str(root / "views")]) == 0
    return root / "views"


@pytest.fixture(scope="module")
def served() -> Iterator[tuple[str, subprocess.Popen[str]]]:
    """`adqn serve` in its own process on a free port, until it reports ready."""
    port = free_port()
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    argv = [sys.executable, "-c", CLI, "serve", "--model", str(tiny_model()), "--port", str(port)]
    process = subprocess.Popen(
        [*argv, "--threads", "1"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    base_url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120.0
    try:
        while True:
            assert process.poll() is None, f"adqn serve exited early:\n{process.communicate()[0]}"
            try:
                if httpx.get(f"{base_url}/readyz", timeout=2.0).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert time.monotonic() < deadline, "adqn serve did not become ready in 120 s"
            time.sleep(0.2)
        yield base_url, process
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=20.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_render_writes_the_files_a_grasp_request_takes(rendered: Path) -> None:
    for camera in CAMERAS:
        meta = json.loads((rendered / f"{camera}_meta.json").read_text())
        assert set(meta) == {"intrinsics", "depth_scale", "T_base_cam"} and meta["depth_scale"] == 0.001
        depth = cv2.imread(str(rendered / f"{camera}_depth.png"), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and depth.shape == (
            meta["intrinsics"]["height"],
            meta["intrinsics"]["width"],
        )
        # Millimetres: the cameras look at the table and objects from 0.2 to 1.5 m away.
        assert 200 < np.median(depth[depth > 0]) < 1500
        color = cv2.imread(str(rendered / f"{camera}_color.png"), cv2.IMREAD_UNCHANGED)
        assert color.dtype == np.uint8 and color.shape == (*depth.shape, 3)
        preview = cv2.imread(str(rendered / f"{camera}_depth_preview.png"))
        # The false-colour image plus the colour bar beside it.
        assert preview.shape[0] == depth.shape[0] and preview.shape[1] > depth.shape[1]
    assert (rendered / "heightmaps.png").is_file()


@pytest.mark.parametrize("camera", FIXED_CAMERAS)
def test_each_rendered_view_posted_unchanged_gets_actions(
    rendered: Path, served: tuple[str, subprocess.Popen[str]], camera: str
) -> None:
    base_url, _ = served
    color = (rendered / f"{camera}_color.png").read_bytes()
    depth = (rendered / f"{camera}_depth.png").read_bytes()
    files = [
        ("color", (f"{camera}_color.png", color, "image/png")),
        ("depth", (f"{camera}_depth.png", depth, "image/png")),
    ]
    # curl's -F "meta=<file" sends the file's text as a plain form field.
    data = {"meta": (rendered / f"{camera}_meta.json").read_text()}
    response = httpx.post(f"{base_url}/v1/grasps", files=files, data=data, timeout=60.0)
    assert response.status_code == 200, response.text
    actions = response.json()["actions"]
    assert actions and len(actions) == 10  # the default top_k
    assert all(action["primitive"] in ("shift", "grasp") for action in actions)


def test_the_server_logged_ready_and_shuts_down_on_interrupt(
    served: tuple[str, subprocess.Popen[str]],
) -> None:
    _, process = served
    process.send_signal(signal.SIGINT)
    output, _ = process.communicate(timeout=30.0)
    # Ctrl-C: uvicorn shuts down gracefully, then the CLI exits 130 as interrupted commands do.
    assert process.returncode == 130, output
    lines = ("server.app: model: ", "server.app: address: http://127.0.0.1:", "server.app: ready in ")
    for line in (*lines, "Application shutdown complete"):
        assert line in output, output
