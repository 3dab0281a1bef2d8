"""The mistakes people make on the command line, each answered by the real console script in a subprocess:
exit code 2, one to three lines on stderr naming the argument and what to do, never a traceback, and for
the usage errors an answer before torch, PyBullet or Open3D is imported.

The time bound is on the CPU seconds the command used, not on wall time: on 2 shared CI cores the wall time
of a 0.2 s command can reach seconds, while importing torch costs its CPU seconds on any machine.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from adqn import SHIPPED_MODEL
from adqn.model.checkpoint import save_checkpoint
from adqn.rl.config import make_train_config

# CPU seconds a usage error may cost: loose (it takes about 0.2 s), but importing torch alone costs seconds.
USAGE_ERROR_CPU_S = 5.0
HEAVY = ("torch", "pybullet", "open3d")


@dataclass(frozen=True)
class Misuse:
    """One wrong command line and what its answer must say."""

    argv: tuple[str, ...]
    says: tuple[str, ...]  # fragments the message must contain: the argument's name, what to do
    usage: bool = True  # checked while parsing (time-bounded); False: checked by the command itself


def misuse(*argv: str, says: tuple[str, ...], usage: bool = True) -> Misuse:
    return Misuse(argv=argv, says=says, usage=usage)


MISUSES = {
    # A file of the wrong kind where a checkpoint or a model is expected, said for what it is.
    "export an ONNX model": misuse(
        "export", str(SHIPPED_MODEL), "--out", "x.onnx", says=("checkpoint", "is an ONNX model", "run folder")
    ),
    "export a folder that is no run": misuse(
        "export", "notrun", "--out", "x.onnx", says=("checkpoint", "checkpoints/latest.pt")
    ),
    "eval a scene as a model": misuse(
        "eval", "--model", "x=scene.json", "--out", "ev", says=("--model", "is a JSON file", ".onnx")
    ),
    "eval a method that is no model": misuse(
        "eval", "--method", "x=scene.json", "--out", "ev", says=("--method", "is a JSON file")
    ),
    "eval an ONNX model without card": misuse(
        "eval", "--model", "nocard.onnx", "--out", "ev", says=("--model", "model card", "adqn export")
    ),
    # Training configuration.
    "train an unknown key": misuse(
        "train",
        "--set",
        "bogus=1",
        "--out",
        "new-run",
        says=("--set bogus", "no such config key", "batch_size"),
    ),
    "train a misspelt nested key": misuse(
        "train", "--set", "episode.objectz=3", "--out", "new-run", says=("did you mean episode.objects",)
    ),
    "train a bad value": misuse(
        "train", "--set", "batch_size=abc", "--out", "new-run", says=("--set batch_size", "abc", "integer")
    ),
    "train an impossible combination": misuse(
        "train", "--set", "snapshot_every=7", "--out", "new-run", says=("--set snapshot_every", "multiple")
    ),
    "train into a folder of something else": misuse(
        "train", "--out", "notrun", says=("--out notrun", "not a training run", "--resume")
    ),
    "train into a file": misuse("train", "--out", "scene.json", says=("--out scene.json", "folder")),
    "train over an existing run": misuse(
        "train", "--out", "finished", says=("--out finished", "already holds a training run", "--resume")
    ),
    "resume nothing": misuse("train", "--resume", "--out", "nothere", says=("--resume", "no run at nothere")),
    "resume a finished run": misuse(
        "train",
        "--resume",
        "--out",
        "finished",
        "--max-actions",
        "30",
        says=("--resume", "is finished", "30 actions", "--max-actions"),
        usage=False,  # reads the checkpoint's counters (torch), still before the simulator is built
    ),
    # Paths that do not exist, in every subcommand.
    "sim render": misuse("sim", "render", "nope.json", says=("argument scene", "no such file: nope.json")),
    "export checkpoint": misuse(
        "export", "nope.pt", "--out", "x.onnx", says=("argument checkpoint", "nope.pt")
    ),
    "export evaluation": misuse(
        "export",
        "run",
        "--out",
        "x.onnx",
        "--evaluation",
        "nope.json",
        says=("argument --evaluation", "nope.json"),
    ),
    "eval model": misuse(
        "eval", "--model", "nope.onnx", "--out", "ev", says=("argument --model", "nope.onnx")
    ),
    "eval cases": misuse(
        "eval",
        "--method",
        "heuristic",
        "--cases",
        "nope",
        "--out",
        "ev",
        says=("argument --cases", "no such folder"),
    ),
    "pick-loop scene": misuse("pick-loop", "--scene", "nope.json", says=("argument --scene", "nope.json")),
    "pick-loop model": misuse("pick-loop", "--model", "nope.onnx", says=("argument --model", "nope.onnx")),
    "pick-loop cell": misuse("pick-loop", "--cell", "nope.yaml", says=("argument --cell", "nope.yaml")),
    "calibrate cell": misuse("calibrate", "--cell", "nope.yaml", says=("argument --cell", "nope.yaml")),
    "calibrate poses": misuse("calibrate", "--poses", "nope.json", says=("argument --poses", "nope.json")),
    "calibrate solve": misuse("calibrate", "solve", "nope", says=("argument samples", "no such folder")),
    "calibrate verify": misuse(
        "calibrate", "verify", "nope.yaml", says=("argument calibration", "nope.yaml")
    ),
    "calibrate verify samples": misuse(
        "calibrate",
        "verify",
        "scene.json",
        "--samples",
        "nope",
        says=("argument --samples", "no such folder"),
    ),
    "doctor cell": misuse("doctor", "--cell", "nope.yaml", says=("argument --cell", "nope.yaml")),
    "demo model": misuse("demo", "--model", "nope.onnx", says=("argument --model", "nope.onnx")),
    # The grasp server's own checks.
    "serve port": misuse("serve", "--port", "99999", says=("--port", "99999")),
    "serve model missing": misuse("serve", "--model", "nope.onnx", says=("--model", "nope.onnx")),
    "serve model not ONNX": misuse("serve", "--model", "scene.json", says=("--model", "scene.json")),
    "serve model without card": misuse("serve", "--model", "nocard.onnx", says=("--model", "card")),
}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the files the misuses name: a scene, a folder of something else, a finished run."""
    root = tmp_path_factory.mktemp("misuse")
    (root / "scene.json").write_text(json.dumps({"objects": []}))
    (root / "notrun").mkdir()
    (root / "notrun" / "notes.txt").write_text("not a run")
    (root / "nocard.onnx").symlink_to(SHIPPED_MODEL)  # a real ONNX model, no card beside it
    run = root / "finished"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(make_train_config("cpu").model_dump(mode="json")))
    save_checkpoint(run / "checkpoints" / "latest.pt", {"state": {"actions": 30, "episodes": 2}})
    (root / "run").symlink_to(run)
    return root


@pytest.mark.parametrize("case", list(MISUSES.values()), ids=list(MISUSES))
def test_a_misuse_gets_a_short_answer_naming_the_argument(case: Misuse, workdir: Path) -> None:
    before = _children_cpu()
    done = subprocess.run(
        [sys.executable, "-m", "adqn.cli.main", *case.argv],
        cwd=workdir,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    cpu = _children_cpu() - before
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert 1 <= len(lines) <= 3, done.stderr
    for fragment in case.says:
        assert fragment in done.stderr, done.stderr
    assert not (workdir / "new-run").exists(), "a refused train must not create its run folder"
    if case.usage:
        assert cpu < USAGE_ERROR_CPU_S, f"{cpu:.1f} CPU s: something heavy was imported before the check"


# Runs each usage error through main() in one process, then names the heavy modules it imported.
DRIVER = """
import json, sys
from adqn.cli.main import main
codes = []
for argv in json.loads(sys.argv[1]):
    try:
        codes.append(main(argv))
    except SystemExit as stop:
        codes.append(stop.code)
print(json.dumps({"codes": codes, "heavy": [m for m in HEAVY if m in sys.modules]}))
"""


def test_usage_errors_import_neither_torch_nor_pybullet_nor_open3d(workdir: Path) -> None:
    argvs = [list(case.argv) for case in MISUSES.values() if case.usage and case.argv[0] != "serve"]
    done = subprocess.run(
        [sys.executable, "-c", f"HEAVY = {HEAVY!r}\n{DRIVER}", json.dumps(argvs)],
        cwd=workdir,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["codes"] == [2] * len(argvs), done.stderr
    assert report["heavy"] == []


def _env() -> dict[str, str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "COLUMNS": "120"}
    env.pop("ADQN_MODEL", None)
    return env


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime
