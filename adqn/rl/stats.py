"""Training statistics: the per-action log (log.jsonl) and the rolling figures shown while training."""

from __future__ import annotations

import json
import time
from collections import deque
from pathlib import Path

import numpy as np

from adqn.actions import Primitive
from adqn.rl.collect import Seen, Step, TrainState


class RunStats:
    """Appends one record per action to ``log_path`` and keeps the last 50 grasps' outcomes."""

    def __init__(self, log_path: Path) -> None:
        self.log_path = log_path
        self.recent_grasps: deque[bool] = deque(maxlen=50)

    @property
    def rolling_grasp_success(self) -> float:
        """Success rate of the last 50 grasps."""
        return float(np.mean(self.recent_grasps)) if self.recent_grasps else 0.0

    def record(
        self,
        state: TrainState,
        seen: Seen,
        step: Step,
        loss: float | None,
        *,
        explored: bool,
        epsilon: float,
        demonstrated: bool = False,
    ) -> None:
        """Log the action just counted in ``state``."""
        action, outcome = step.action, step.outcome
        if action.primitive is Primitive.GRASP:
            self.recent_grasps.append(bool(outcome.success))
        record = {
            "action": state.actions,
            "episode": state.episodes,
            "primitive": action.primitive.value,
            "pixel": [action.row, action.col],
            "rotation": action.rotation,
            "q": float(action.score),
            "explored": explored,
            "demonstrated": demonstrated,
            "max_shift_q": float(seen.q.shift_q.max()),
            "max_grasp_q": float(seen.q.grasp_q.max()),
            # Each head's best Q over the cells the policy may choose: what the shift-or-grasp choice
            # compares, so their histograms show whether the two heads share one scale.
            **best_q_by_head(seen),
            "scene": state.scene_kind,
            "reward": float(step.reward),
            "success": bool(outcome.success),
            "objects_left": int(outcome.objects_left),
            "loss": loss,
            "epsilon": epsilon,
            "sim_time": float(outcome.sim_time),
            # From the start of the action to its update: what an action costs the run.
            "wall_time": float(time.monotonic() - step.started),
            "stamp": time.time(),
        }
        with self.log_path.open("a") as f:
            f.write(json.dumps(record) + "\n")

    def truncate(self, actions: int) -> None:
        """Drop log lines of actions after a checkpoint, so a resumed log stays continuous."""
        if not self.log_path.exists():
            return
        kept = [
            line
            for line in self.log_path.read_text().splitlines()
            if line.strip() and json.loads(line)["action"] <= actions
        ]
        self.log_path.write_text("".join(line + "\n" for line in kept))


def best_q_by_head(seen: Seen) -> dict[str, float]:
    """{"best_shift_q", "best_grasp_q"}: each head's largest Q over the cells the policy may choose."""
    shift, grasp = seen.allowed
    return {"best_shift_q": float(shift.max()), "best_grasp_q": float(grasp.max())}
