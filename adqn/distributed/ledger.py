"""Where every action of an actor-learner run went: stored in the replay, or discarded with a reason."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

# actor-died: the unfinished episode of an actor that died; run-ended: the unfinished episodes of the actors
# when the run stopped; past-limit: actions of a finished episode beyond --max-actions or max_episodes;
# learner-stopped: episodes still in flight when the learner stopped without finishing (they were acted
# before its last checkpoint but not yet stored, and are gone with it).
DiscardReason = Literal["actor-died", "run-ended", "past-limit", "learner-stopped"]


@dataclass
class Ledger:
    """Counts of actions acted, stored and discarded (by reason) over the run's whole life."""

    acted: int = 0
    stored: int = 0
    discarded: dict[str, int] = field(default_factory=dict)

    def discard(self, reason: DiscardReason, actions: int) -> None:
        """Count ``actions`` acted actions that will never reach the replay."""
        if actions:
            self.discarded[reason] = self.discarded.get(reason, 0) + actions

    @property
    def in_flight(self) -> int:
        """Actions acted but neither stored nor discarded yet (episodes still being played or sent)."""
        return self.acted - self.stored - sum(self.discarded.values())

    def as_dict(self) -> dict[str, object]:
        """Plain form, for checkpoints and the run's summary."""
        return {"acted": self.acted, "stored": self.stored, "discarded": dict(self.discarded)}
