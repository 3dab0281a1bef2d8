"""The operator page in a real headless Chromium (driven by Playwright) against a real uvicorn server.

Needs the ``dev`` extra (Playwright's Python package) and the system's Chromium: Playwright's own browser
download is not used, so the test runs offline. Set ADQN_UI_SCREENSHOT to a path to keep the screenshot.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import httpx
import pytest

from hardware.types import RGBDFrame
from server.runner import BackgroundServer
from tests.server.conftest import API_KEY, grasp_request, serve

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page

POSTED = 3
TIMEOUT_MS = 60_000  # generous: the test machines are often busy


def chromium_path() -> str:
    """The system's Chromium, or a failure saying what to install."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found is not None:
            return found
    pytest.fail(
        "the operator page test needs Chromium on PATH: install it (Debian: `apt-get install chromium`, "
        "Ubuntu: `snap install chromium`); Playwright drives the system's browser, it downloads none"
    )


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail("the operator page test needs Playwright: install the dev extra, pip install -e '.[dev]'")
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=chromium_path(), headless=True)
        yield launched
        launched.close()


def post_frames(server: BackgroundServer, frames: list[RGBDFrame], headers: dict[str, str]) -> str:
    """Post the frames POSTED times; returns the id of the model that answered."""
    with httpx.Client(base_url=server.base_url, timeout=60.0, headers=headers) as http:
        for _ in range(POSTED):
            files, data = grasp_request(frames, top_k=5)
            response = http.post("/v1/grasps", files=files, data=data)
            assert response.status_code == 200, response.text
    return str(response.json()["model"]["id"])


def wait_for_decisions(page: Page, count: int) -> None:
    """Wait until ``count`` decision cards are shown and every picture in them has loaded."""
    page.wait_for_function(
        """count => {
            const images = [...document.querySelectorAll('.decision img')];
            return images.length === count && images.every(i => i.complete && i.naturalWidth > 0);
        }""",
        arg=count,
        timeout=TIMEOUT_MS,
    )


def test_the_page_shows_the_posted_decisions(
    browser: Browser, scene: list[RGBDFrame], tmp_path: Path
) -> None:
    server = serve(ui_decisions=8)
    try:
        served = post_frames(server, scene, {})
        page = browser.new_page(viewport={"width": 1400, "height": 1100})
        requested: list[str] = []
        page.on("request", lambda request: requested.append(request.url))
        page.goto(f"{server.base_url}/ui")
        wait_for_decisions(page, POSTED)
        assert page.inner_text("#model-id") == served
        assert page.inner_text("#requests") == str(POSTED)
        assert page.inner_text("#errors-4xx") == "0"
        assert page.inner_text("#p50").endswith(" ms")
        titles = page.locator(".decision h2").all_inner_texts()
        assert [title.split()[0] for title in titles] == [f"#{i}" for i in range(POSTED, 0, -1)]
        # Each card lists the five actions the request asked for, with their Q values.
        assert page.locator(".decision table tr").count() == POSTED * (1 + 5)
        assert "inference" in page.locator(".decision .timings").first.inner_text()
        screenshot = page.screenshot(path=tmp_path / "operator-page.png", full_page=True)
        page.close()
    finally:
        server.stop()
    assert screenshot[:8] == b"\x89PNG\r\n\x1a\n"
    if "ADQN_UI_SCREENSHOT" in os.environ:
        Path(os.environ["ADQN_UI_SCREENSHOT"]).write_bytes(screenshot)
    # Offline: nothing but the server itself and the pictures it sent (blob: URLs) was asked for.
    assert requested and all(url.startswith((server.base_url, "blob:")) for url in requested), requested


def test_a_keyed_server_asks_for_the_key_then_shows_the_decisions(
    browser: Browser, scene: list[RGBDFrame]
) -> None:
    server = serve(api_key=API_KEY, ui_decisions=8)
    try:
        keyed = {"X-API-Key": API_KEY}
        served = post_frames(server, scene, keyed)
        page = browser.new_page()
        page.goto(f"{server.base_url}/ui")
        page.wait_for_selector("#key-form:not([hidden])", timeout=TIMEOUT_MS)
        assert page.locator(".decision").count() == 0
        assert page.inner_text("#status") == "needs the API key"
        page.fill("#key", API_KEY)
        page.click("#key-form button")
        wait_for_decisions(page, POSTED)
        assert page.inner_text("#model-id") == served
        page.close()
    finally:
        server.stop()
