"""What an actor sends the learner: one finished episode, recorded as the collector wrote it.

The actor's collector writes to an :class:`EpisodeRecorder` instead of a replay: the same calls, in the
same order, with ids local to the episode. The learner replays them into the run's replay
(:mod:`adqn.distributed.commit`), so a transition is completed, terminated and checkpointed exactly as in
the in-process loop. Nothing of an episode reaches the replay before the episode is over: an actor that
dies loses its unfinished episode and nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from adqn.rl.replay import StoredObservation


@dataclass(frozen=True)
class ObservationOp:
    """An observation was stored (its arrays are ``FinishedEpisode.observations[obs_id]``)."""

    obs_id: int


@dataclass(frozen=True)
class TransitionOp:
    """A transition was stored, awaiting its s' (``slot`` indexes ``FinishedEpisode.acted``)."""

    slot: int
    obs_id: int
    primitive: int
    rotation: int
    row: int
    col: int


@dataclass(frozen=True)
class CompletionOp:
    """A stored transition got its s' and the acting policy's max_a Q(s', a)."""

    slot: int
    next_obs_id: int
    next_max_q: float


@dataclass(frozen=True)
class TerminationOp:
    """A stored transition is terminal (the scene was cleared, or it ended without an s')."""

    slot: int


Op = ObservationOp | TransitionOp | CompletionOp | TerminationOp


@dataclass(frozen=True)
class ActedStep:
    """One action of an actor, as the learner logs it and rewards it.

    ``policy_version`` is the learner's update count when the weights that chose it were published;
    the reward is computed by the learner (its running shift expectation is the run's one), from
    ``success``, ``dx`` and ``scene_changed``.
    """

    primitive: str
    row: int
    col: int
    rotation: int
    q: float
    explored: bool
    demonstrated: bool
    max_shift_q: float
    max_grasp_q: float
    success: bool
    scene_changed: bool
    dx: float | None
    objects_left: int
    objects_lost: int
    sim_time: float
    wall_time: float
    acted_stamp: float  # time.time() when the action ended, in the actor
    epsilon: float
    policy_version: int


@dataclass(frozen=True)
class FinishedEpisode:
    """An episode's observations, the collector's writes in order, and each action's facts."""

    observations: list[StoredObservation]
    ops: list[Op]
    acted: list[ActedStep]


@dataclass
class EpisodeRecorder:
    """A :class:`adqn.rl.collect.TransitionSink` that keeps one episode in memory."""

    observations: list[StoredObservation] = field(default_factory=list)
    ops: list[Op] = field(default_factory=list)
    acted: list[ActedStep] = field(default_factory=list)
    _transitions: int = 0

    def add_observation(self, obs: StoredObservation) -> int:
        """Keep an observation; returns its id within the episode."""
        self.observations.append(obs)
        self.ops.append(ObservationOp(len(self.observations) - 1))
        return len(self.observations) - 1

    def add(
        self,
        *,
        obs_id: int,
        primitive: int,
        rotation: int,
        row: int,
        col: int,
        reward: float,
        step: int,
        demonstrated: bool = False,
    ) -> int:
        """Record a transition (the learner computes its reward and its step number, and reads whether it
        was demonstrated from the action's :class:`ActedStep`)."""
        slot = self._transitions
        self._transitions += 1
        self.ops.append(TransitionOp(slot, obs_id, primitive, rotation, row, col))
        return slot

    def complete(self, slot: int, *, next_obs_id: int, next_max_q: float) -> None:
        """Record s' and its value for a transition."""
        self.ops.append(CompletionOp(slot, next_obs_id, float(next_max_q)))

    def terminate(self, slot: int) -> None:
        """Record that a transition is terminal."""
        self.ops.append(TerminationOp(slot))

    @property
    def actions(self) -> int:
        """Transitions recorded so far."""
        return self._transitions

    def finish(self) -> FinishedEpisode:
        """The episode as it is sent; the recorder starts afresh.

        Raises:
            RuntimeError: when an action's facts are missing (a bug in the actor).
        """
        if len(self.acted) != self._transitions:
            raise RuntimeError(f"{self._transitions} transitions but {len(self.acted)} actions recorded")
        episode = FinishedEpisode(self.observations, self.ops, self.acted)
        self.observations, self.ops, self.acted, self._transitions = [], [], [], 0
        return episode
