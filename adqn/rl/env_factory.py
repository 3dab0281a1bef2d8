"""The simulated cell that training acts in, built from a run's config.

One construction for the in-process trainer (``adqn train``), the Ray cell actors and the scaling
benchmark, so all of them train in the same cell: the run's heightmap grid and cameras, training objects,
and picked objects removed once lifted unless the run asks for them to be carried to the bin.
"""

from __future__ import annotations

from adqn.rl.config import TrainConfig
from adqn.sim.env import SimEnv
from adqn.sim.perturb import Perturbation
from hardware.config import CellConfig


def training_env(config: TrainConfig, *, seed: int | None = None) -> SimEnv:
    """A simulated cell for ``config``'s training run (close it when done).

    Args:
        config: the run's config (heightmap grid, cameras, whether picked objects go to the bin, domain
            randomisation: a fresh perturbation of the cell each episode up to its levels).
        seed: seeds the cameras' noise; None takes the run's seed (an actor passes its own).

    Returns:
        The connected environment, on the training split of the object library.
    """
    return SimEnv(
        CellConfig(),
        config.heightmap,
        cameras=config.cameras,
        split="train",
        seed=config.seed if seed is None else seed,
        carry_to_bin=not config.remove_picked_objects,
        randomise=Perturbation.from_mapping(config.domain_randomisation)
        if config.domain_randomisation
        else None,
    )
