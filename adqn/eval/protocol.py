"""The paper's test protocol (section 4.3): every method, every case, several seeded runs.

A run loads a case into a fresh simulated cell (its own camera-noise seed), then lets the agent act
greedily (epsilon 0, no learning) until every object is picked or the action limit (2 x m; 3 x N for
VPG's cases) is reached. Every action counts: failed grasps, shifts that moved nothing, actions the arm
could not reach, and objects pushed out of the workspace or dropped on the way to the bin. Runs are
independent tasks spread over worker processes, each with its own PyBullet client.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import pybullet as p

from adqn.actions import Action
from adqn.agents import Agent, AgentSpec, Observation, describe_model, load_predictor, make_agent
from adqn.agents.base import RankedActions
from adqn.agents.memory import FailureMemory, RememberingAgent
from adqn.agents.oracles import PrivilegedAgent
from adqn.eval.cases import EvalCase, check_heightmap_spec
from adqn.eval.families import scene_families
from adqn.eval.metrics import RunRecord
from adqn.eval.pictures import step_picture
from adqn.eval.runs import EndReason, RunOutcome, action_record, step_log
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import make_heightmaps
from adqn.progress import Progress
from adqn.recording.cycle_data import CycleData
from adqn.recording.steps import action_cycle
from adqn.sim.env import SimEnv, StepResult
from adqn.sim.perturb import Perturbation
from hardware.config import CellConfig

if TYPE_CHECKING:
    from adqn.recording.run_log import RunLog


@dataclass(frozen=True)
class ProtocolConfig:
    """How the benchmark runs.

    Attributes:
        runs: runs per case (the paper: 10).
        seed: base seed; run k of case i uses ``seed + 1000 i + k`` for the camera noise and the agent.
        top_k: actions the agent ranks per step (the best one is executed).
        cameras: which of the cell's cameras observe.
        vpg_failure_streak: VPG's cases stop a run after more failed/no-change actions in a row.
        strip_cases: the first run of this many cases per method keeps pictures for the image strip.
        strip_steps: pictures kept per such run.
        threads: inference threads per worker (None: the runtime's default).
        perturbation: the cell differs from what it believes (:mod:`adqn.sim.perturb`), drawn per run
            from the run's seed; None: as configured.
        level_table: level each view on its table before fusion (:mod:`adqn.perception.leveling`).
        record: a folder for a Rerun recording of every run (``SUITE-METHOD-CASE-runK.rrd``; needs
            rerun-sdk); None: no recordings.
    """

    runs: int = 10
    seed: int = 0
    top_k: int = 10
    cameras: tuple[str, ...] = ("overhead", "oblique")
    vpg_failure_streak: int = 10
    strip_cases: int = 3
    strip_steps: int = 6
    threads: int | None = None
    perturbation: Perturbation | None = None
    level_table: bool = False
    record: Path | None = None

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ValueError(f"runs must be at least 1, got {self.runs}")
        if self.top_k < 1:
            raise ValueError(f"top_k must be at least 1, got {self.top_k}")


@dataclass(frozen=True)
class RunTask:
    """One run to execute in a worker."""

    method: AgentSpec
    case: EvalCase
    case_index: int
    run: int
    seed: int
    keep_frames: bool
    config: ProtocolConfig
    cell: CellConfig


def run_seed(base: int, case_index: int, run: int) -> int:
    """Seed of run ``run`` of case ``case_index``: every method sees the same noise in the same run."""
    return base + 1000 * case_index + run


def prepare_methods(methods: Sequence[AgentSpec], cases: Sequence[EvalCase]) -> list[AgentSpec]:
    """Check every method before any run starts and fill in what model files say about themselves.

    Raises:
        ValueError: for duplicate names, or a model whose grid does not cover the cases' workspace
            (``CaseError``).
        FileNotFoundError: for a missing model file or card.
        PredictorUnavailableError: if a model is given but the predictor cannot be imported.
    """
    names = [m.name for m in methods]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"method names must be unique; repeated: {duplicates} (name models as NAME=PATH)")
    prepared = []
    for method in methods:
        if method.kind != "model":
            prepared.append(method)
            continue
        if method.model_path is None:
            raise ValueError(f"method {method.name!r} is a model but has no model path")
        info = describe_model(method.model_path)
        check_heightmap_spec(info.spec, cases, what=f"model {method.name} ({method.model_path})")
        load_predictor(method.model_path)  # a broken file fails here, not in a worker mid-benchmark
        prepared.append(replace(method, trained_method=info.method, spec=info.spec))
    return prepared


def make_tasks(
    methods: Sequence[AgentSpec], cases: Sequence[EvalCase], config: ProtocolConfig, cell: CellConfig
) -> list[RunTask]:
    """Every (method, case, run) of the benchmark; case indices count within each suite."""
    tasks = []
    for method in methods:
        shown = 0
        for suite in dict.fromkeys(c.suite for c in cases):
            for index, case in enumerate(c for c in cases if c.suite == suite):
                keep = shown < config.strip_cases
                shown += keep
                for run in range(config.runs):
                    seed = run_seed(config.seed, index, run)
                    tasks.append(RunTask(method, case, index, run, seed, keep and run == 0, config, cell))
    return tasks


def evaluate(
    methods: Sequence[AgentSpec],
    cases: Sequence[EvalCase],
    config: ProtocolConfig,
    *,
    cell: CellConfig | None = None,
    workers: int = 2,
    progress: bool = True,
    runner: Callable[[Sequence[RunTask], int], Iterator[RunOutcome]] | None = None,
) -> list[RunOutcome]:
    """Run the protocol; outcomes come back ordered by method, suite, case and run.

    Args:
        methods: prepared methods (see :func:`prepare_methods`).
        cases: the cases of one or more suites (outcomes follow the order the suites first appear in).
        config: runs, seeds, pictures.
        cell: the simulated cell (the default cell if None).
        workers: processes running cases in parallel; 1 runs everything in this process.
        progress: show a progress bar.
        runner: runs the tasks, ``workers`` at a time, yielding outcomes in any order (default: local
            processes; :class:`adqn.distributed.evaluation.RayRuns` runs them on a Ray cluster).
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    tasks = make_tasks(methods, cases, config, cell or CellConfig())
    bar = Progress(len(tasks), desc="eval", unit="run", enabled=progress)
    outcomes = []
    try:
        for outcome in (runner or _execute_all)(tasks, workers):
            outcomes.append(outcome)
            bar.update(1, last=f"{outcome.method}/{outcome.record.case}")
    finally:
        bar.close()
    order = {m.name: i for i, m in enumerate(methods)}
    suites = {suite: i for i, suite in enumerate(dict.fromkeys(c.suite for c in cases))}
    outcomes.sort(key=lambda o: (order[o.method], suites[o.suite], o.case_index, o.record.run))
    return outcomes


def _execute_all(tasks: Sequence[RunTask], workers: int) -> Iterator[RunOutcome]:
    if workers == 1 or len(tasks) <= 1:
        yield from map(execute, tasks)
        return
    # "spawn": a PyBullet client must never be shared with a forked child. Inference threads per worker
    # are set where each predictor is made (ProtocolConfig.threads).
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers) as pool:
        yield from pool.imap_unordered(execute, tasks)


def execute(task: RunTask) -> RunOutcome:
    """One run in a fresh simulated cell whose cameras draw noise (and any perturbation) from the run's
    seed."""
    method = task.method
    spec = method.spec or HeightmapSpec.from_workspace(task.cell.workspace)
    env = SimEnv(
        task.cell,
        spec,
        cameras=task.config.cameras,
        split="test",
        seed=task.seed,
        carry_to_bin=True,
        perturbation=task.config.perturbation,
        level_table=task.config.level_table,
    )
    recording = _open_recording(task)
    try:
        agent = make_agent(method, seed=task.seed, threads=task.config.threads)
        streak = task.config.vpg_failure_streak if task.case.suite == "vpg" else None
        outcome = run_episode(
            env,
            agent,
            task.case,
            run=task.run,
            seed=task.seed,
            top_k=task.config.top_k,
            failure_streak=streak,
            frames=task.config.strip_steps if task.keep_frames else 0,
            recording=recording,
        )
    finally:
        env.close()
        if recording is not None:
            recording.close()
    outcome.method = method.name
    outcome.case_index = task.case_index
    return outcome


def run_episode(
    env: SimEnv,
    agent: Agent,
    case: EvalCase,
    *,
    run: int = 0,
    seed: int = 0,
    top_k: int = 10,
    failure_streak: int | None = None,
    frames: int = 0,
    memory: FailureMemory | None = None,
    recording: RunLog | None = None,
) -> RunOutcome:
    """One run of one case: act until the table is clear, the action limit is reached, or the agent stalls.

    Args:
        env: the simulated cell (any previous scene is cleared).
        agent: the method; its best-ranked action is executed each step.
        case: the case and its action limit.
        run: run index (recorded).
        seed: run seed (recorded).
        top_k: actions the agent ranks per step.
        failure_streak: stop once more than this many actions in a row failed (VPG's cases); None never.
        frames: keep a picture of the first this-many steps (heightmaps with the chosen action).
        memory: the run's failure memory (None: a fresh one that avoids); its repeats are recorded.
        recording: the Rerun log each step is written to (None: none).
    """
    outcome, bodies = _start_run(env, agent, case, run=run, seed=seed)
    record = outcome.record
    remembering = RememberingAgent(agent, memory or FailureMemory())
    streak = 0
    while True:
        end = _end_before_acting(env, record, case, streak=streak, failure_streak=failure_streak)
        if end is not None:
            outcome.end = end
            break
        # What env.observe() fuses, with the frames kept: a remote agent sends those to its server.
        views = env.capture()
        seen = Observation(views, make_heightmaps(views, env.spec))
        decision = remembering.act(seen, top_k=top_k)
        if not decision.actions:
            outcome.end = "no-action"
            break
        result, sim_error = _step(env, decision.actions[0], remembering)
        record.repeated_failures = remembering.memory.repeated_failures
        _book(outcome, seen, decision, result, frames=frames, bodies=bodies)
        streak = 0 if result.success else streak + 1
        if recording is not None:
            recording.log_cycle(_cycle(len(record.actions), seen, decision, result))
        if sim_error:
            outcome.end, outcome.error = "sim-error", result.error
            break
    return outcome


def _start_run(
    env: SimEnv, agent: Agent, case: EvalCase, *, run: int, seed: int
) -> tuple[RunOutcome, tuple[int, ...]]:
    """Load the case: the run's outcome so far, and the objects' body ids in scene order (to say which
    object a grasp picked; empty, so unknown, if any was lost while the case settled)."""
    env.reset(scene=case.scene)
    if isinstance(agent, PrivilegedAgent):  # an oracle reads the simulator's object poses
        agent.bind(env)
    # Objects that roll out of the workspace while the case settles are lost, not quietly dropped from m.
    record = RunRecord(
        case.name, case.objects, seed=seed, run=run, objects_lost=case.objects - env.objects_left
    )
    families = scene_families(case.scene)
    outcome = RunOutcome(agent.name, case.suite, 0, record, "action-limit", object_families=families)
    return outcome, tuple(env.objects) if env.objects_left == len(case.scene.objects) else ()


def _book(
    outcome: RunOutcome,
    seen: Observation,
    decision: RankedActions,
    result: StepResult,
    *,
    frames: int,
    bodies: tuple[int, ...],
) -> None:
    """Count an executed step in the run's record and log, and keep its picture while ``frames`` allow."""
    action, record = decision.actions[0], outcome.record
    record.actions.append(action_record(action, result, decision.inference_time))
    record.objects_lost += result.objects_lost
    picked = bodies.index(result.picked) if result.picked in bodies else None
    outcome.steps.append(step_log(action, result, decision.inference_time, picked))
    if len(outcome.frames) < frames:
        outcome.frames.append(step_picture(seen.heightmaps, action, result, step=len(record.actions)))


def _open_recording(task: RunTask) -> RunLog | None:
    """The run's Rerun log under the config's ``record`` folder, or None."""
    folder = task.config.record
    if folder is None:
        return None
    from adqn.recording.run_log import RunLog  # rerun-sdk, only where recordings are asked for

    name = f"{task.case.suite}-{task.method.name}-{task.case.name}-run{task.run}"
    return RunLog(folder / f"{name}.rrd", name=name)


def _cycle(index: int, seen: Observation, decision: RankedActions, result: StepResult) -> CycleData:
    """Step ``index`` of a run as a recorded cycle: its views, Q maps, ranked actions and outcome."""
    error = f", not executed: {result.error}" if result.error else ""
    return action_cycle(
        index,
        decision.actions[0],
        success=result.success,
        phases=result.phases,
        duration=result.sim_time,
        frames=seen.frames,
        heightmaps=seen.heightmaps,
        q_maps=decision.q_maps,
        proposals=decision.actions,
        detail=f"{result.objects_left} objects left, decided in {decision.inference_time:.3f} s{error}",
    )


def _end_before_acting(
    env: SimEnv, record: RunRecord, case: EvalCase, *, streak: int, failure_streak: int | None
) -> EndReason | None:
    """Why the run ends before its next action (the table is empty, the limit or the failure streak is
    reached), or None to go on."""
    if env.objects_left == 0:
        return "cleared" if record.picks >= case.objects else "workspace-empty"
    if len(record.actions) >= case.action_limit:
        return "action-limit"
    if failure_streak is not None and streak > failure_streak:
        return "stalled"
    return None


def _step(env: SimEnv, action: Action, agent: RememberingAgent) -> tuple[StepResult, bool]:
    """Execute an action; a simulator failure becomes a failed step (and True) instead of an exception.

    The outcome is told to the agent's failure memory.

    The simulated cell may refuse to go on (e.g. a trajectory that no longer starts where contact has
    pushed the arm). That action counts as a failure and the run ends there; the report counts such runs.
    """
    started = env.cell.clock.now()
    try:
        result = env.step(action)
    except (ValueError, p.error) as err:
        failed = StepResult(
            primitive=action.primitive,
            success=False,
            scene_changed=False,
            dx=None,
            picked=None,
            objects_left=env.objects_left,
            objects_lost=0,
            sim_time=env.cell.clock.now() - started,
            error=f"simulator error: {type(err).__name__}: {err}",
        )
        return failed, True
    agent.record(action, result.success)
    return result, False
