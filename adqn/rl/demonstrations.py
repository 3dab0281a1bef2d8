"""Demonstrations: a privileged oracle acts in place of epsilon-greedy in some training actions.

The oracle (:class:`adqn.agents.oracles.OracleAgent`) reads the simulated cell's object poses and answers
with a base-frame action; the collector stores only the Q-map cell of that action (primitive, rotation,
pixel) and executes it from the heightmap exactly as it would execute the network's choice. So a
demonstration differs from an explored action only in which cell was tried: Q-learning learns from it
off-policy, and nothing privileged reaches the network's inputs or the evaluated policy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from adqn.actions import NUM_ROTATIONS, Primitive
from adqn.agents.base import Observation
from adqn.policy import QChoice
from adqn.rl.config import TrainConfig

if TYPE_CHECKING:
    from adqn.agents.oracles import OracleAgent
    from adqn.model.qmaps import QMaps
    from adqn.perception.heightmap import Heightmaps


class Demonstrator:
    """Chooses, with the config's probability, the oracle's first action for an observation.

    Args:
        config: the run's config (its ``demonstrations`` and method).
        oracle: the oracle, already bound to the training environment.
    """

    def __init__(self, config: TrainConfig, oracle: OracleAgent) -> None:
        if config.network.num_rotations != NUM_ROTATIONS:
            raise ValueError(
                f"demonstrations need a network of {NUM_ROTATIONS} rotations (the oracle's pushes and grasps "
                f"come in {NUM_ROTATIONS} yaws), not {config.network.num_rotations}: set "
                "demonstrations.fraction=0 or model.num_rotations"
            )
        self.config = config.demonstrations
        self.oracle = oracle

    def choose(
        self, heightmaps: Heightmaps, q: QMaps, *, actions: int, scene: str, rng: np.random.Generator
    ) -> QChoice | None:
        """The oracle's cell for the scene seen as ``heightmaps`` (Q maps ``q``) if this action is drawn to
        be demonstrated, else None."""
        chance = self.config.probability(actions, scene)
        if chance <= 0.0 or rng.random() >= chance:
            return None
        ranked = self.oracle.act(Observation(frames=[], heightmaps=heightmaps), top_k=1)
        if not ranked.actions:
            return None
        action = ranked.actions[0]
        rows, cols = heightmaps.spec.shape
        if not (0 <= action.row < rows and 0 <= action.col < cols):
            return None  # the oracle's pose lies off the heightmap: no cell can say it
        head = q.grasp_q if action.primitive is Primitive.GRASP else q.shift_q
        value = float(head[action.rotation, action.row, action.col])
        return QChoice(
            action.primitive, action.rotation, action.row, action.col, value, explored=True, demonstrated=True
        )


def demonstrator_for(config: TrainConfig, env: object) -> Demonstrator | None:
    """The run's demonstrator, or None when it takes no demonstrations.

    Raises:
        TypeError: if demonstrations are asked for in an environment that is not the simulated cell.
    """
    if config.demonstrations.fraction == 0.0:
        return None
    from adqn.agents.oracles import OracleAgent  # pybullet, only where demonstrations are asked for
    from adqn.sim.env import SimEnv

    if not isinstance(env, SimEnv):
        raise TypeError("demonstrations read the simulated cell's object poses: train in adqn.sim.env.SimEnv")
    oracle = OracleAgent(shifts="shift" in config.primitives)
    oracle.bind(env)
    return Demonstrator(config, oracle)
