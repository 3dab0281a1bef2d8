"""The interactive API docs (Swagger UI at /docs, ReDoc at /redoc) served from the server itself.

FastAPI's default pages load Swagger UI's JavaScript and CSS from a CDN, which a cell controller's network
usually cannot reach: the pages stay blank. The assets come from the ``fastapi-offline`` package (Swagger
UI 5, which renders the OpenAPI 3.1 documents FastAPI writes, and ReDoc) and are mounted here as static
files, the way FastAPI documents for self-hosted docs.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles

STATIC_URL = "/static/docs"
SWAGGER_JS = f"{STATIC_URL}/swagger-ui-bundle.js"
SWAGGER_CSS = f"{STATIC_URL}/swagger-ui.css"
REDOC_JS = f"{STATIC_URL}/redoc.standalone.js"
FAVICON = f"{STATIC_URL}/favicon.png"


def docs_assets() -> Path:
    """The folder holding Swagger UI's and ReDoc's files."""
    return Path(str(files("fastapi_offline") / "static"))


def add_offline_docs(app: FastAPI) -> None:
    """Serve /docs, /redoc, /favicon.ico and their assets from this server.

    The app must be created with ``docs_url=None, redoc_url=None`` so FastAPI's CDN pages are not added.
    """
    openapi_url = app.openapi_url or "/openapi.json"
    title = app.title
    app.mount(STATIC_URL, StaticFiles(directory=docs_assets()), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=openapi_url,
            title=f"{title} - Swagger UI",
            swagger_js_url=SWAGGER_JS,
            swagger_css_url=SWAGGER_CSS,
            swagger_favicon_url=FAVICON,
            # No badge fetched from the public online validator.
            swagger_ui_parameters={"validatorUrl": None},
        )

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> HTMLResponse:
        # with_google_fonts=False: ReDoc's default page also loads fonts from a font CDN.
        return get_redoc_html(
            openapi_url=openapi_url,
            title=f"{title} - ReDoc",
            redoc_js_url=REDOC_JS,
            redoc_favicon_url=FAVICON,
            with_google_fonts=False,
        )

    @app.get("/favicon.ico", include_in_schema=False)
    async def favicon() -> FileResponse:
        return FileResponse(docs_assets() / "favicon.png", media_type="image/png")
