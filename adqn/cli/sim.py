"""`adqn sim`: make scene files and look at them through the simulated cameras."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    """Add the ``sim`` subcommand and its ``scene`` and ``render`` actions."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "sim", help="simulation scenes: generate and render", description="Simulation scenes."
    )
    actions = parser.add_subparsers(dest="sim_command", metavar="ACTION", required=True)

    scene = actions.add_parser(
        "scene",
        help="generate a scene file",
        description="Drop objects into the simulated workspace, let them settle and save the scene as JSON.",
    )
    scene.add_argument("--seed", type=int, default=0, help="random seed (same seed, same scene)")
    scene.add_argument("--objects", type=int, default=10, help="number of objects (1-30)")
    scene.add_argument("--kind", choices=["clutter", "adhesive", "stack"], default="clutter")
    scene.add_argument("--split", choices=["train", "test"], default="train", help="object split")
    scene.add_argument("--out", type=Path, required=True, help="scene JSON to write")
    scene.set_defaults(func=run_scene)

    render = actions.add_parser(
        "render",
        help="render a scene's camera views to PNG",
        description="Load a scene into the simulated cell and write each camera's colour and depth "
        "images and the fused heightmaps as PNG files.",
    )
    render.add_argument("scene", type=Path, help="scene JSON file")
    render.add_argument(
        "--out", type=Path, default=None, help="folder for the PNGs (default: beside the scene)"
    )
    render.set_defaults(func=run_render)


def run_scene(args: argparse.Namespace) -> int:
    """Generate and save one scene."""
    from adqn.sim.arrangements import generate_scene_file

    path = generate_scene_file(
        seed=args.seed, objects=args.objects, kind=args.kind, split=args.split, out=args.out
    )
    print(f"wrote {path}")
    return 0


def run_render(args: argparse.Namespace) -> int:
    """Render every configured camera and the heightmaps of a scene."""
    from adqn.perception.grid import HeightmapSpec
    from adqn.perception.heightmap import make_heightmaps
    from adqn.sim.env import SimEnv
    from adqn.sim.scene import Scene
    from adqn.viz import depth_image, heightmap_image, write_png
    from hardware.config import CellConfig

    scene = Scene.load(args.scene)
    out: Path = args.out or args.scene.with_suffix("")
    out.mkdir(parents=True, exist_ok=True)
    config = CellConfig()
    names = tuple(cam.name for cam in config.cameras)
    env = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), cameras=names)
    try:
        env.reset(scene=scene)
        frames = env.capture()
        for frame in frames:
            write_png(out / f"{frame.camera}_color.png", frame.color)
            write_png(out / f"{frame.camera}_depth.png", depth_image(frame.depth))
        fixed = [f for f in frames if config.camera(f.camera).mount == "fixed"]
        heightmaps = make_heightmaps(fixed, env.spec)
        write_png(out / "heightmaps.png", heightmap_image(heightmaps))
    finally:
        env.close()
    print(f"wrote {len(frames) * 2 + 1} images to {out}")
    return 0
