"""/docs and /redoc render from the server's own files: no URL on them leaves the server."""

from __future__ import annotations

import re
from urllib.parse import urljoin, urlsplit

import httpx
import pytest

from server.runner import BackgroundServer

# Every URL a page loads: src= and href= attributes, and the spec url given to Swagger UI / ReDoc.
URL = re.compile(r"""(?:src|href|spec-url)\s*=\s*["']([^"']+)["']|\burl\s*:\s*["']([^"']+)["']""")


def page_urls(html: str) -> list[str]:
    return [a or b for a, b in URL.findall(html)]


@pytest.mark.parametrize("path", ["/docs", "/redoc"])
def test_docs_pages_load_every_asset_from_this_server(server: BackgroundServer, path: str) -> None:
    with httpx.Client(base_url=server.base_url, timeout=30.0) as client:
        page = client.get(path)
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        urls = page_urls(page.text)
        # The page's script, stylesheet (Swagger UI), favicon and the OpenAPI document at least.
        assert len(urls) >= (4 if path == "/docs" else 3), urls
        origin = urlsplit(server.base_url).netloc
        for url in urls:
            absolute = urljoin(server.base_url + path, url)
            assert urlsplit(absolute).netloc == origin, f"{path} loads {url} from another host"
            asset = client.get(absolute)
            assert asset.status_code == 200, f"{url}: {asset.status_code}"
            assert len(asset.content) > 0
        # No other absolute http(s) URL anywhere in the page (fonts, validator badge, CDN fallbacks).
        assert not re.search(r"https?://", page.text), page.text


def test_swagger_ui_is_version_5_or_later(server: BackgroundServer) -> None:
    # FastAPI writes OpenAPI 3.1 documents; Swagger UI 4 refuses them ("Unable to render this definition").
    with httpx.Client(base_url=server.base_url, timeout=30.0) as client:
        assert client.get("/openapi.json").json()["openapi"].startswith("3.1")
        bundle = client.get("/static/docs/swagger-ui-bundle.js").text
    assert "isOAS31" in bundle


def test_favicon_and_missing_assets(server: BackgroundServer) -> None:
    with httpx.Client(base_url=server.base_url, timeout=30.0) as client:
        favicon = client.get("/favicon.ico")
        assert favicon.status_code == 200 and favicon.content.startswith(b"\x89PNG")
        assert client.get("/static/docs/no-such-file.js").status_code == 404
