"""The training command a model card records rebuilds the run's config; the commit names the code."""

from __future__ import annotations

import shlex
import subprocess
from pathlib import Path

from adqn.cli.train import parse_overrides
from adqn.rl.config import make_train_config
from adqn.rl.provenance import source_commit, train_command


def rebuilt(command: str) -> tuple[dict[str, object], list[str]]:
    """The config the command would train, and its arguments."""
    words = shlex.split(command)
    assert words[:2] == ["adqn", "train"]
    args = dict(zip(words[2::2], words[3::2], strict=True))
    sets = [value for flag, value in zip(words[2::2], words[3::2], strict=True) if flag == "--set"]
    config = make_train_config(args["--preset"], args["--method"], **parse_overrides(sets))
    return config.model_dump(mode="json"), words


def test_the_preset_itself_needs_no_overrides() -> None:
    config = make_train_config("cpu", "vpg")
    assert train_command(config, "vpg-cpu", 1500) == (
        "adqn train --preset cpu --method vpg --out runs/vpg-cpu --max-actions 1500"
    )


def test_every_changed_setting_is_in_the_command_and_rebuilds_the_config() -> None:
    config = make_train_config(
        "cpu", "adqn", seed=7, batch_size=8, episode={"objects": 6}, reward={"shift_clip": 0.25}
    )
    command = train_command(config, "adqn-b8", 300)
    dumped, words = rebuilt(command)
    assert dumped == config.model_dump(mode="json")
    assert "--set" in words and "seed=7" in words and "episode.objects=6" in words
    assert "/" not in command.replace("runs/adqn-b8", "")  # no local path


def git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True, text=True).stdout


def test_the_commit_is_marked_dirty_when_tracked_files_changed(tmp_path: Path) -> None:
    git(tmp_path, "init", "-q")
    (tmp_path / "a.txt").write_text("one\n")
    git(tmp_path, "add", "a.txt")
    git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    head = git(tmp_path, "rev-parse", "HEAD").strip()
    (tmp_path / "untracked.txt").write_text("not part of the code\n")
    assert source_commit(tmp_path) == head
    (tmp_path / "a.txt").write_text("two\n")
    assert source_commit(tmp_path) == f"{head}-dirty"


def test_outside_a_repository_there_is_no_commit(tmp_path: Path) -> None:
    assert source_commit(tmp_path) is None
