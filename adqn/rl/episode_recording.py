"""Training episodes as Rerun recordings: what the learner saw, its Q maps and what it did.

``adqn train --record-every N`` writes every N-th episode to ``RUN/recordings/episode-NNNNN.rrd`` in the
pick loop's layout (:mod:`adqn.recording.run_log`): the cameras' frames, the heightmaps, the Q maps of the
chosen rotation, the chosen action as a gripper pose in the base frame, the primitive's phases and its
outcome, with the reward and whether the action was greedy, explored or demonstrated. One entry per action
on the ``cycle`` timeline (numbered by the run's action count); ``adqn view`` opens it.
"""

from __future__ import annotations

from pathlib import Path

from adqn.policy import QChoice
from adqn.recording.run_log import RunLog
from adqn.recording.steps import action_cycle
from adqn.rl.collect import Seen, Step
from hardware.types import RGBDFrame

RECORDINGS = "recordings"


class EpisodeRecorder:
    """Writes every ``every``-th episode of a run into ``run_dir/recordings``.

    Raises:
        ValueError: if ``every`` is below 1.
        ViewerUnavailableError: (on the first recorded action) if rerun-sdk is not installed.
    """

    def __init__(self, run_dir: Path, every: int) -> None:
        if every < 1:
            raise ValueError(f"--record-every must be 1 or more (every N-th episode), not {every}")
        self.folder = run_dir / RECORDINGS
        self.every = every
        self._episode: int | None = None
        self._log: RunLog | None = None

    def record(
        self, *, episode: int, action: int, seen: Seen, step: Step, choice: QChoice, frames: list[RGBDFrame]
    ) -> None:
        """Log action number ``action`` of ``episode`` if that episode is one to record."""
        if episode % self.every != 0:
            self.close()
            return
        if self._episode != episode:
            self.close()
            path = self.folder / f"episode-{episode:05d}.rrd"
            self._log = RunLog(path, name=f"{self.folder.parent.name} episode {episode}")
            self._episode = episode
        assert self._log is not None
        outcome = step.outcome
        how = "demonstrated" if choice.demonstrated else "explored" if choice.explored else "greedy"
        cycle = action_cycle(
            action,
            step.action,
            success=outcome.success,
            phases=outcome.phases,
            duration=outcome.sim_time,
            frames=frames,
            heightmaps=seen.heightmaps,
            q_maps=seen.q,
            detail=f"reward {step.reward:+.2f}, {how}, Q {choice.q:.3f}, {outcome.objects_left} objects left",
        )
        self._log.log_cycle(cycle)

    def close(self) -> None:
        """Finish the episode being written, if any."""
        if self._log is not None:
            self._log.close()
        self._log, self._episode = None, None
