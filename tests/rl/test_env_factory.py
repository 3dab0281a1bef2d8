"""The training cell is built from the run's config: its grid, cameras, seed and what happens to a pick."""

from __future__ import annotations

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
