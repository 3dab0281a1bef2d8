"""The commands a new user runs first: `adqn demo` and `adqn serve` find the shipped model by default."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

import adqn
from adqn.cli import demo, serve
from adqn.cli.main import UserError
from server.settings import ServerSettings
from tests.inference import tiny_model


def parse(module: object, argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="adqn")
    module.register(parser.add_subparsers())  # type: ignore[attr-defined]
    return parser.parse_args(argv)


def test_shipped_model_lives_in_the_repository_models_folder() -> None:
    assert Path(adqn.__file__).resolve().parents[1] / "models" == adqn.MODELS_DIR
    assert adqn.SHIPPED_MODEL == adqn.MODELS_DIR / "adqn.onnx"


def test_demo_runs_the_model_when_model_and_card_are_there() -> None:
    model = tiny_model()
    args = parse(demo, ["demo", "--model", str(model), "--seed", "3"])
    argv = demo.demo_argv(args)
    assert argv[argv.index("--model") + 1] == str(model)
    assert argv[argv.index("--seed") + 1] == "3"
    assert "--agent" not in argv


def test_demo_falls_back_to_the_heuristic_and_says_so_without_a_card(tmp_path: Path) -> None:
    model = tmp_path / "adqn.onnx"
    model.write_bytes(tiny_model().read_bytes())  # the model without its card
    args = parse(demo, ["demo", "--model", str(model)])
    argv = demo.demo_argv(args)
    assert "--model" not in argv
    assert argv[argv.index("--agent") + 1] == "heuristic"


def test_demo_defaults_to_the_shipped_model() -> None:
    assert parse(demo, ["demo"]).model == adqn.SHIPPED_MODEL


def test_serve_without_model_serves_the_shipped_one(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    served: list[ServerSettings] = []
    monkeypatch.delenv("ADQN_MODEL", raising=False)
    monkeypatch.setattr(serve, "SHIPPED_MODEL", tiny_model())

    # The real runner is replaced: it takes the settings and the port socket bound before the model loads.
    def run_server(settings: ServerSettings, sock: object = None) -> bool:
        served.append(settings)
        return True

    monkeypatch.setattr("server.runner.run_server", run_server)
    monkeypatch.chdir(tmp_path)  # the default must not depend on the working directory
    assert serve.run(parse(serve, ["serve"])) == 0
    assert served[0].model == tiny_model()


def test_serve_without_any_model_says_how_to_get_one(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("ADQN_MODEL", raising=False)
    monkeypatch.setattr(serve, "SHIPPED_MODEL", tmp_path / "missing.onnx")
    with pytest.raises(UserError, match="adqn export"):
        serve.run(parse(serve, ["serve"]))
