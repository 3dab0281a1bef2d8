"""The training cell is built from the run's config: its grid, cameras, seed and what happens to a pick."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from adqn.rl.config import make_train_config
from adqn.rl.env_factory import training_env
from tests.rl.conftest import tiny_overrides


def test_the_training_cell_follows_the_run_config() -> None:
    config = make_train_config("cpu", "adqn", **tiny_overrides(seed=11, cameras=["overhead"]))
    env = training_env(config)
    try:
        assert env.spec == config.heightmap
        assert env.cameras == ("overhead",)
        assert (env.split, env.seed, env.carry_to_bin) == ("train", 11, False)
        env.reset(kind="clutter", objects=2, seed=3)
        assert env.observe().depth.shape == config.heightmap.shape
    finally:
        env.close()


def test_an_actor_seed_and_carrying_to_the_bin_are_honoured() -> None:
    config = make_train_config("cpu", "adqn", **tiny_overrides(remove_picked_objects=False))
    env = training_env(config, seed=42)
    try:
        assert (env.seed, env.carry_to_bin) == (42, True)
    finally:
        env.close()


def test_domain_randomisation_is_off_by_default_and_draws_a_cell_per_episode_when_set() -> None:
    plain = training_env(make_train_config("cpu", "adqn", **tiny_overrides(cameras=["overhead"])))
    plain.close()
    assert plain.randomise is None
    levels = {"camera_mm": 3.0, "tilt_deg": 10.0}
    config = make_train_config(
        "cpu", "adqn", **tiny_overrides(cameras=["overhead"], domain_randomisation=levels)
    )
    env = training_env(config)
    try:
        assert env.randomise is not None and env.randomise.changes() == levels
        poses = []
        for seed in (3, 4):
            env.reset(kind="clutter", objects=1, seed=seed)
            poses.append(env.capture()[0].T_base_cam)
        assert not np.allclose(poses[0], poses[1])  # a fresh draw per episode
    finally:
        env.close()


def test_an_unknown_randomisation_key_is_refused_with_the_valid_ones() -> None:
    with pytest.raises(ValidationError, match=r"unknown perturbation key.*valid keys: camera_mm in"):
        make_train_config("cpu", "adqn", domain_randomisation={"camera_cm": 3})
    with pytest.raises(ValidationError, match="tilt_deg=90 is out of range"):
        make_train_config("cpu", "adqn", domain_randomisation={"tilt_deg": 90})
