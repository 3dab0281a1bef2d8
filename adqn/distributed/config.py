"""How actor-learner training spreads its actors (a run's TrainConfig says what is learned)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class FleetConfig(BaseModel):
    """The actors of an actor-learner run and how the learner feeds them weights.

    Attributes:
        actors: cell actors, each one Ray actor with its own simulated cell.
        publish_every: learner updates between publications of new weights to the actors.
        epsilon_alpha: exploration spread (Ape-X): actor i of N explores with eps ** (1 + alpha i / (N - 1)),
            eps being the run's schedule at its episode count; 0 gives every actor the schedule itself.
        in_flight: actions queued on each actor, so it acts while the learner is busy with an update.
        actor_cpus: CPUs each actor asks Ray for (its simulator and its forward passes).
        max_restarts: replacements of dead actors before the run gives up (a cell that keeps crashing).
        report_timeout_s: how long no actor may report before the learner logs a warning (it keeps waiting
            while the cluster answers).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    actors: int = Field(..., ge=1)
    publish_every: int = Field(10, ge=1)
    epsilon_alpha: float = Field(0.0, ge=0.0)
    in_flight: int = Field(2, ge=1)
    actor_cpus: float = Field(1.0, gt=0.0)
    max_restarts: int = Field(20, ge=0)
    report_timeout_s: float = Field(120.0, gt=0.0)

    def actor_epsilon(self, index: int, epsilon: float) -> float:
        """The exploration rate of actor ``index`` when the run's schedule is at ``epsilon``."""
        if self.actors == 1 or self.epsilon_alpha == 0.0:
            return epsilon
        return float(epsilon ** (1.0 + self.epsilon_alpha * index / (self.actors - 1)))
