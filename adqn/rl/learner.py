"""The Q-network, its target copy and the TD update (no environment, no replay logic here)."""

from __future__ import annotations

import contextlib
import copy
import logging
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray

from adqn.cpu import CpuInfo, Precision, auto_precision, native_bf16, read_cpu_info
from adqn.model.config import ModelConfig
from adqn.model.inputs import network_inputs
from adqn.model.network import ADQNNet, FeatureRotationNet, build_network
from adqn.model.qmaps import QMaps, compute_q_maps
from adqn.model.rotation import rotated_pixel
from adqn.perception.heightmap import Heightmaps
from adqn.rl.config import TrainConfig
from adqn.rl.margin import choosable_cells, large_margin_loss
from adqn.rl.replay import Batch

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Compute:
    """How the networks compute on this machine: the resolved precision and memory format, and why.

    Attributes:
        precision: "bf16" (autocast) or "fp32"; the weights and the optimiser state are fp32 either way.
        channels_last: whether activations and weights use the NHWC memory format.
        cpu: the CPU's model name.
        reason: why this precision, in words (logged, and kept in the run's checkpoints).
    """

    precision: Precision
    channels_last: bool
    cpu: str
    reason: str


def resolve_compute(config: TrainConfig, cpu: CpuInfo | None = None) -> Compute:
    """Resolve ``precision`` and ``channels_last`` of a config for a CPU (this machine's by default).

    "auto" precision is bf16 where the CPU computes bf16 natively and fp32 otherwise; "auto" channels_last
    follows the precision, since NHWC pays off with bf16 kernels and slows fp32 ones on AVX2 CPUs
    (BENCHMARKS.md, training speed). An explicit setting wins; bf16 on a CPU without native bf16 is
    logged as a warning, because torch then emulates it at several times the cost of fp32.
    """
    cpu = cpu or read_cpu_info()
    if config.precision == "auto":
        choice = auto_precision(cpu)
        precision, reason = choice.precision, choice.reason
    else:
        precision, reason = config.precision, "set in the config"
        if precision == "bf16" and not native_bf16(cpu.flags):
            logger.warning(
                "precision bf16 was set, but %s lacks amx_bf16/avx512_bf16: bf16 autocast is emulated and "
                "several times slower than fp32 here (--set precision=auto chooses fp32)",
                cpu.model,
            )
    channels_last = config.channels_last if isinstance(config.channels_last, bool) else precision == "bf16"
    logger.info("precision: %s, channels_last: %s (%s)", precision, channels_last, reason)
    return Compute(precision=precision, channels_last=channels_last, cpu=cpu.model, reason=reason)


@dataclass(frozen=True)
class _Executed:
    """Rotated inputs of a mini-batch's executed actions and where each action sits in its frame."""

    color: torch.Tensor
    depth: torch.Tensor
    row: torch.Tensor
    col: torch.Tensor
    grasp: torch.Tensor  # bool per entry: read the grasp map (else the shift map)
    sample: torch.Tensor  # the batch index each entry labels
    rotation: torch.Tensor  # the rotation index of each entry


class QLearner:
    """Online and target ADQN networks with Adam and a Huber TD loss on the executed action only.

    A method without a target network (``TrainConfig.keeps_target`` false: vanilla Q-learning) has
    ``target`` None, and asking for the target's Q maps is an error.
    """

    def __init__(
        self, model_config: ModelConfig, train_config: TrainConfig, *, cpu: CpuInfo | None = None
    ) -> None:
        torch.manual_seed(train_config.seed)
        self.model_config = model_config
        self.config = train_config
        # Resolved once: every forward and update of this learner computes the same way.
        self.compute = resolve_compute(train_config, cpu)
        self.online: ADQNNet = build_network(model_config)
        if self.compute.channels_last:
            self.online = self.online.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        # Vanilla Q-learning keeps no target copy: its bootstrap is the online net's (config.keeps_target).
        self.target: ADQNNet | None = None
        if train_config.keeps_target:
            self.target = copy.deepcopy(self.online)
            self.target.eval()
            for p in self.target.parameters():
                p.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=train_config.learning_rate)
        self.updates = 0

    # -- inference ------------------------------------------------------------------------------
    def q_maps(self, heightmaps: Heightmaps, *, network: str = "online") -> QMaps:
        """16-rotation forward pass of one observation, maps rotated back to the heightmap grid.

        Raises:
            ValueError: for ``network="target"`` when this learner keeps no target network.
        """
        net = self.online if network == "online" else self._target_net()
        was_training = net.training
        net.eval()

        def forward(color: torch.Tensor, depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            with torch.no_grad(), self._autocast():
                shift_q, grasp_q = net(color, depth)
            return shift_q, grasp_q

        try:
            return compute_q_maps(
                forward,
                heightmaps,
                num_rotations=self.model_config.num_rotations,
                padded_size=self.model_config.input_size,
                rotate=self.model_config.rotate,
                channels_last=self.compute.channels_last,
            )
        finally:
            net.train(was_training)

    def target_q_maps(self, heightmaps: Heightmaps) -> QMaps:
        """The target network's Q maps of one observation (Double DQN's bootstrap reads them)."""
        return self.q_maps(heightmaps, network="target")

    # -- learning -------------------------------------------------------------------------------
    def update(self, batch: Batch, states: Sequence[Heightmaps]) -> float:
        """One TD step on a mini-batch.

        Args:
            batch: sampled transitions.
            states: per sample, the observation s (``Batch.states`` gives them from the replay).

        Returns:
            The loss before the step: the Huber TD loss, plus the weighted large-margin loss of the
            demonstrated samples where ``demonstrations.margin`` is set (:mod:`adqn.rl.margin`).
        """
        cfg = self.config
        # Target y = r + gamma * max_a Q(s', a); terminal transitions keep only r.
        bootstrap = np.where(batch.done, 0.0, batch.next_max_q)
        targets = torch.as_tensor(batch.reward + cfg.gamma * bootstrap, dtype=torch.float32)

        executed = self._executed(batch, states, symmetry=cfg.grasp_symmetry_labels)
        self.online.train()
        shift_q, grasp_q = self._forward(executed)
        q_pred = self._pick(shift_q, grasp_q, executed)
        loss = F.smooth_l1_loss(q_pred, targets[executed.sample], beta=cfg.huber_delta)
        shown = torch.as_tensor(batch.demonstrated)[executed.sample]
        if cfg.demonstrations.margin > 0.0 and bool(shown.any()):
            margin = self._margin(shift_q, grasp_q, executed, shown, states)
            loss = loss + cfg.demonstrations.margin_weight * margin

        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        self.optimizer.step()
        self.updates += 1
        if self.target is not None and self.updates % cfg.target_sync_every == 0:
            self.sync_target()
        return float(loss.detach())

    def executed_q(self, batch: Batch, states: Sequence[Heightmaps]) -> NDArray[np.float32]:
        """The online Q of each transition's executed action (the value its loss trains), without a step."""
        executed = self._executed(batch, states, symmetry=False)
        self.online.eval()
        with torch.no_grad():
            return self._pick(*self._forward(executed), executed).numpy().astype(np.float32)

    def sync_target(self) -> None:
        """Copy the online weights into the target network.

        Raises:
            ValueError: when this learner keeps no target network.
        """
        self._target_net().load_state_dict(self.online.state_dict())

    # -- persistence ----------------------------------------------------------------------------
    def state_dict(self) -> dict[str, object]:
        """Everything needed to resume learning (no "target" entry without a target network)."""
        state: dict[str, object] = {
            "online": self.online.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
        }
        if self.target is not None:
            state["target"] = self.target.state_dict()
        return state

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore from ``state_dict()``."""
        self.online.load_state_dict(state["online"])  # type: ignore[arg-type]
        if self.target is not None:
            self.target.load_state_dict(state["target"])  # type: ignore[arg-type]
        self.optimizer.load_state_dict(state["optimizer"])  # type: ignore[arg-type]
        self.updates = int(state["updates"])  # type: ignore[call-overload]

    # -- helpers --------------------------------------------------------------------------------
    def _target_net(self) -> ADQNNet:
        if self.target is None:
            method = self.config.method
            raise ValueError(f"method {method!r} keeps no target network: it bootstraps from the online one")
        return self.target

    def _executed(self, batch: Batch, states: Sequence[Heightmaps], *, symmetry: bool) -> _Executed:
        rotations_of = self.model_config.num_rotations
        # A feature-rotation network takes each state once, unrotated, and rotates inside (q_at).
        rotate_features = self.model_config.rotate == "features"
        colors, depths, rows, cols, heads, samples, turns = [], [], [], [], [], [], []
        for i, state in enumerate(states):
            rotations = [int(batch.rotation[i])]
            if symmetry and batch.primitive[i] == 1:
                # A grasp at yaw + pi closes the same jaws on the same object: a second, free label.
                rotations.append((rotations[0] + rotations_of // 2) % rotations_of)
            color_rot, depth_rot = network_inputs(
                state,
                num_rotations=rotations_of,
                padded_size=self.model_config.input_size,
                rotations=[0] if rotate_features else rotations,
                channels_last=self.compute.channels_last,
            )
            if rotate_features:
                colors.append(color_rot)
                depths.append(depth_rot)
            for j, rotation in enumerate(rotations):
                pixel = rotated_pixel(
                    int(batch.row[i]),
                    int(batch.col[i]),
                    rotation,
                    height=state.depth.shape[0],
                    width=state.depth.shape[1],
                    num_rotations=rotations_of,
                    padded_size=self.model_config.input_size,
                )
                if not rotate_features:
                    colors.append(color_rot[j : j + 1])
                    depths.append(depth_rot[j : j + 1])
                rows.append(pixel.row)
                cols.append(pixel.col)
                heads.append(int(batch.primitive[i]))
                samples.append(i)
                turns.append(rotation)
        return _Executed(
            color=torch.cat(colors),
            depth=torch.cat(depths),
            row=torch.as_tensor(rows),
            col=torch.as_tensor(cols),
            grasp=torch.as_tensor(heads) == 1,
            sample=torch.as_tensor(samples),
            rotation=torch.as_tensor(turns),
        )

    def _margin(
        self,
        shift_q: torch.Tensor,
        grasp_q: torch.Tensor,
        executed: _Executed,
        shown: torch.Tensor,
        states: Sequence[Heightmaps],
    ) -> torch.Tensor:
        """The large-margin loss of the demonstrated entries among ``executed``."""
        entries = torch.nonzero(shown).flatten()
        allowed = choosable_cells(
            [states[int(executed.sample[e])] for e in entries],
            [int(executed.rotation[e]) for e in entries],
            primitives=self.config.primitives,
            num_rotations=self.model_config.num_rotations,
            padded_size=self.model_config.input_size,
        )
        maps = torch.cat([shift_q[entries], grasp_q[entries]], dim=1).float()
        shown_cfg = self.config.demonstrations
        same_within_px = (
            shown_cfg.margin_same_m / self.config.heightmap.resolution
            if shown_cfg.margin_rivals == "all"
            else math.inf  # every cell of the demonstrated head is the same choice: no rival
        )
        return large_margin_loss(
            maps,
            allowed,
            head=executed.grasp[entries].long(),
            row=executed.row[entries],
            col=executed.col[entries],
            margin=self.config.demonstrations.margin,
            same_within_px=same_within_px,
        )

    def _forward(self, executed: _Executed) -> tuple[torch.Tensor, torch.Tensor]:
        """The online net's [N, 1, S, S] shift and grasp maps of each entry, in its rotated frame."""
        with self._autocast():
            if isinstance(self.online, FeatureRotationNet):
                # Inputs are one per sample (sample i is row i), each rotated inside the heads.
                shift_q, grasp_q = self.online.q_at(
                    executed.color, executed.depth, source=executed.sample, rotation=executed.rotation
                )
            else:
                shift_q, grasp_q = self.online(executed.color, executed.depth)
        return shift_q, grasp_q

    @staticmethod
    def _pick(shift_q: torch.Tensor, grasp_q: torch.Tensor, executed: _Executed) -> torch.Tensor:
        idx = torch.arange(len(executed.row))
        # Only the executed pixel and rotation, in the rotated frame the net saw.
        q_shift = shift_q[idx, 0, executed.row, executed.col].float()
        q_grasp = grasp_q[idx, 0, executed.row, executed.col].float()
        return torch.where(executed.grasp, q_grasp, q_shift)

    @contextlib.contextmanager
    def _autocast(self) -> Iterator[None]:
        if self.compute.precision == "bf16":
            with torch.autocast("cpu", dtype=torch.bfloat16):
                yield
        else:
            yield
