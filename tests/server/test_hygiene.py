"""Secrets stay out of logs and the process list; off loopback, only known Host names and keyed docs."""

from __future__ import annotations

import argparse
import logging
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from pydantic import ValidationError

from adqn.cli import serve as serve_cli
from adqn.cli.main import UserError, build_parser
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings
from tests.inference import tiny_model
from tests.server.conftest import API_KEY

CELL_HOST = "grasp-server.cell.example"


def test_a_key_in_the_query_string_is_refused_and_kept_out_of_the_access_log(
    keyed_server: BackgroundServer, caplog: pytest.LogCaptureFixture
) -> None:
    # Finding: a query-string key landed in the access log.
    with (
        caplog.at_level(logging.INFO, logger="uvicorn.access"),
        httpx.Client(base_url=keyed_server.base_url, timeout=10.0) as http,
    ):
        assert http.get("/v1/model", params={"api_key": API_KEY}).status_code == 401
        assert http.get("/healthz", params={"token": API_KEY, "x": "1"}).status_code == 200
    access = [record.getMessage() for record in caplog.records if record.name == "uvicorn.access"]
    assert any("/v1/model?<redacted>" in line for line in access), access
    assert any("/healthz?<redacted>" in line for line in access), access
    assert not any(API_KEY in line for line in access), access


def _serve_args(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["serve", "--model", str(tiny_model()), *argv])


def test_the_api_key_comes_from_a_file_or_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    # Finding: --api-key was the one way to give the key, visible to anyone listing processes.
    key_file = tmp_path / "api-key"
    key_file.write_text(API_KEY + "\n")
    monkeypatch.delenv("ADQN_API_KEY", raising=False)
    with caplog.at_level(logging.WARNING, logger="adqn.cli.serve"):
        settings = serve_cli.build_settings(_serve_args("--api-key-file", str(key_file)))
        assert settings.api_key_value == API_KEY
        assert not caplog.records
        monkeypatch.setenv("ADQN_API_KEY", API_KEY)
        assert serve_cli.build_settings(_serve_args()).api_key_value == API_KEY
        assert not caplog.records
        monkeypatch.delenv("ADQN_API_KEY")
        flag = serve_cli.build_settings(_serve_args("--api-key", API_KEY))
    assert flag.api_key_value == API_KEY
    warnings = [record.getMessage() for record in caplog.records]
    assert len(warnings) == 1 and "visible in the process list" in warnings[0]
    assert "--api-key-file" in warnings[0] and "ADQN_API_KEY" in warnings[0]


def test_a_missing_or_empty_key_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(UserError, match=r"--api-key-file: .*missing.* does not exist"):
        serve_cli.build_settings(_serve_args("--api-key-file", str(tmp_path / "missing")))
    empty = tmp_path / "empty"
    empty.write_text("\n")
    with pytest.raises(ValidationError, match="is empty"):
        ServerSettings(model=tiny_model(), api_key_file=empty)
    with pytest.raises(ValidationError, match="not both"):
        ServerSettings(model=tiny_model(), api_key=API_KEY, api_key_file=empty)


@pytest.fixture(scope="module")
def public_server() -> Iterator[BackgroundServer]:
    """An app configured for a public address (served on loopback for the test) with a Host allow-list."""
    settings = ServerSettings(
        model=tiny_model(),
        host="0.0.0.0",
        api_key=API_KEY,
        allowed_hosts=[CELL_HOST],
        threads=1,
        warmup_runs=0,
    )
    running = BackgroundServer(create_app(settings)).start()
    yield running
    running.stop()


def test_off_loopback_only_allowed_host_names_are_served(public_server: BackgroundServer) -> None:
    # Finding: any Host header was served (DNS rebinding reaches such a server from a browser).
    with httpx.Client(base_url=public_server.base_url, timeout=10.0) as http:
        refused = http.get("/healthz", headers={"Host": "attacker.example"})
        assert refused.status_code == 400
        assert "attacker.example" in refused.json()["detail"]
        assert "ADQN_ALLOWED_HOSTS" in refused.json()["detail"]
        assert http.get("/healthz", headers={"Host": f"{CELL_HOST}:8000"}).status_code == 200


def test_off_loopback_docs_and_schema_need_the_key(public_server: BackgroundServer) -> None:
    # Finding: /docs and /openapi.json were open off loopback.
    with httpx.Client(base_url=public_server.base_url, timeout=10.0, headers={"Host": CELL_HOST}) as http:
        for path in ("/docs", "/redoc", "/openapi.json"):
            assert http.get(path).status_code == 401, path
            assert http.get(path, headers={"X-API-Key": API_KEY}).status_code == 200, path


def test_on_loopback_the_docs_stay_open(server: BackgroundServer) -> None:
    with httpx.Client(base_url=server.base_url, timeout=10.0, headers={"Host": "anything.example"}) as http:
        assert http.get("/openapi.json").status_code == 200
        assert http.get("/docs").status_code == 200


def test_the_host_allow_list_defaults_to_this_machine_off_loopback() -> None:
    settings = ServerSettings(model=tiny_model(), host="192.0.2.10", api_key=API_KEY)
    hosts = settings.host_allow_list()
    assert hosts is not None and "192.0.2.10" in hosts and "localhost" in hosts
    assert ServerSettings(model=tiny_model()).host_allow_list() is None  # loopback: no check
