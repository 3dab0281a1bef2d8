"""Agents: anything that looks at an observation and proposes ranked actions.

One :class:`Agent` protocol (``act(observation, *, top_k) -> RankedActions``) serves evaluation, the pick
loop, demos and tests: the scripted baselines (:mod:`~adqn.agents.scripted`), a learned model in process
(:mod:`~adqn.agents.learned`) and the grasp server over REST (:mod:`~adqn.agents.remote`), each made from
a spec by :func:`~adqn.agents.registry.make_agent`.
"""

from adqn.agents.base import Agent, Observation, RankedActions
from adqn.agents.learned import (
    ModelInfo,
    PredictorAgent,
    PredictorUnavailableError,
    describe_model,
    load_predictor,
    make_model_agent,
)
from adqn.agents.registry import AgentSpec, make_agent, model_available
from adqn.agents.remote import RemoteAgent, ServerOptions
from adqn.agents.scripted import HeuristicAgent, RandomAgent
from adqn.perception.heightmap import OBJECT_HEIGHT

__all__ = [
    "OBJECT_HEIGHT",
    "Agent",
    "AgentSpec",
    "HeuristicAgent",
    "ModelInfo",
    "Observation",
    "PredictorAgent",
    "PredictorUnavailableError",
    "RandomAgent",
    "RankedActions",
    "RemoteAgent",
    "ServerOptions",
    "describe_model",
    "load_predictor",
    "make_agent",
    "make_model_agent",
    "model_available",
]
