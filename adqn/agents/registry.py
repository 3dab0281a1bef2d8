"""Every agent from one spec: ``heuristic``, ``random``, a model file, or ``http://host:port``.

Evaluation, the pick loop and the demo name their agent with an :class:`AgentSpec` (or its string form)
and get it from :func:`make_agent`; none of them chooses between agent classes itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from adqn.agents.base import Agent
from adqn.agents.learned import PredictorAgent, load_predictor, make_model_agent
from adqn.agents.remote import RemoteAgent, ServerOptions
from adqn.agents.scripted import HeuristicAgent, RandomAgent
from adqn.perception.grid import HeightmapSpec

if TYPE_CHECKING:
    from adqn.inference.predictor import BasePredictor

AgentKind = Literal["random", "heuristic", "oracle-grasp", "oracle-shift", "model", "server"]
SCRIPTED: tuple[AgentKind, ...] = ("random", "heuristic")
# Privileged, sim-only agents (adqn.agents.oracles): they need the simulated cell bound to them.
ORACLES: tuple[AgentKind, ...] = ("oracle-grasp", "oracle-shift")
SERVER_SCHEMES = ("http://", "https://")


@dataclass(frozen=True)
class AgentSpec:
    """Which agent to make.

    Attributes:
        name: its name in reports ("" for the agent's own: the scripted agent's, ``predictor:<model id>``
            for a model, ``server:<model>@<sha>`` for a server).
        kind: random, heuristic, model (``model_path``) or server (``url``).
        model_path: an .onnx file with its card, a checkpoint .pt or a run folder.
        trained_method: for models: adqn, vpg, grasp-only or dqn (from the card or checkpoint); it decides
            the primitives (grasping-only never shifts) and whether they are drawn at random (DQN).
        spec: for models, the grid they were trained on (filled in by whoever read the model's card).
        url: for a server, e.g. ``http://127.0.0.1:8000``.
        primitives: the primitives a model or server may choose; None: what the trained method chooses.
    """

    name: str
    kind: AgentKind
    model_path: Path | None = None
    trained_method: str = "adqn"
    spec: HeightmapSpec | None = None
    url: str | None = None
    primitives: tuple[str, ...] | None = None

    @classmethod
    def parse(cls, value: str, *, name: str = "", primitives: tuple[str, ...] | None = None) -> AgentSpec:
        """The spec a string names: ``heuristic``, ``random``, ``http(s)://host:port`` or a model path."""
        if value in SCRIPTED or value in ORACLES:
            return cls(name=name or value, kind=value)  # type: ignore[arg-type]
        if value.startswith(SERVER_SCHEMES):
            return cls(name=name, kind="server", url=value, primitives=primitives)
        if not value:
            raise ValueError("an agent spec is heuristic, random, a model path or http://host:port; got ''")
        return cls(name=name, kind="model", model_path=Path(value), primitives=primitives)


# Models loaded in this process, by file: a benchmark's runs share one predictor per worker.
_PREDICTORS: dict[Path, BasePredictor] = {}


def make_agent(
    spec: AgentSpec | str, *, seed: int = 0, threads: int | None = None, server: ServerOptions | None = None
) -> Agent:
    """The agent ``spec`` names.

    Args:
        spec: the agent, or its string form (see :meth:`AgentSpec.parse`).
        seed: seeds the random agent and a DQN model's primitive draw.
        threads: inference threads of a model (None: the runtime's default); a model is loaded once per
            process.
        server: how to talk to a server.

    Raises:
        ValueError: a model spec without a path or a server spec without a URL.
        PredictorUnavailableError, FileNotFoundError, ValueError: from loading a model.
        ServerUnavailableError: if the server cannot be reached.
    """
    if isinstance(spec, str):
        spec = AgentSpec.parse(spec)
    if spec.kind == "random":
        return RandomAgent(seed=seed)
    if spec.kind == "heuristic":
        return HeuristicAgent()
    if spec.kind in ORACLES:
        from adqn.agents.oracles import OracleAgent  # the simulator, only where an oracle is asked for

        return OracleAgent(shifts=spec.kind == "oracle-shift")
    if spec.kind == "server":
        if spec.url is None:
            raise ValueError(f"agent {spec.name!r} is a server but has no URL")
        agent = RemoteAgent.connect(spec.url, options=server, primitives=spec.primitives)
        agent.name = spec.name or agent.name
        return agent
    return _model_agent(spec, seed=seed, threads=threads)


def _model_agent(spec: AgentSpec, *, seed: int, threads: int | None) -> PredictorAgent:
    if spec.model_path is None:
        raise ValueError(f"agent {spec.name!r} is a model but has no model path")
    if spec.model_path not in _PREDICTORS:
        _PREDICTORS[spec.model_path] = load_predictor(spec.model_path, threads=threads)
    predictor = _PREDICTORS[spec.model_path]
    name = spec.name or f"predictor:{getattr(predictor, 'model_id', spec.model_path.stem)}"
    if spec.primitives is not None:  # chosen by the caller: greedy over exactly those
        return PredictorAgent(predictor, name=name, primitives=spec.primitives, seed=seed)
    return make_model_agent(predictor, name=name, trained_method=spec.trained_method, seed=seed)


def model_available(model: Path) -> bool:
    """Whether an ONNX model and its card are both there (the shipped model may not be)."""
    return model.is_file() and model.with_suffix(".json").is_file()
