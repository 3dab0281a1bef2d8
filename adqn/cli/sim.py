"""`adqn sim`: make scene files and case folders, and look at scenes through the simulated cameras."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from adqn.cli.args import existing_file


def register(subparsers: Any) -> None:
    """Add the ``sim`` subcommand and its ``scene``, ``cases`` and ``render`` actions."""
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
    scene.add_argument(
        "--library",
        choices=["mixed", "urdf", "blocks", "families"],
        default="mixed",
        help="what clutter is drawn from: half URDF objects, half toy blocks (mixed), one of the two, or "
        "the procedural shape families (plates, dominoes, bars, spheres, lying cylinders, cups: their "
        "training ranges with --split train, the unseen ranges with --split test)",
    )
    scene.add_argument("--out", type=Path, required=True, help="scene JSON to write")
    scene.set_defaults(func=run_scene)
    _register_cases(actions)

    render = actions.add_parser(
        "render",
        help="render a scene's camera views to PNG (ready to post to `adqn serve`)",
        description="Load a scene into the simulated cell and write, per camera, CAM_color.png (8-bit RGB), "
        "CAM_depth.png (16-bit, millimetres, 0 = invalid), CAM_meta.json (intrinsics, depth_scale, "
        "T_base_cam: the meta part of POST /v1/grasps) and CAM_depth_preview.png (false colour with a "
        "colour bar in metres), plus heightmaps.png fused from the fixed cameras. Post a view with "
        'curl -F color=@overhead_color.png -F depth=@overhead_depth.png -F "meta=<overhead_meta.json" '
        "http://127.0.0.1:8000/v1/grasps",
    )
    render.add_argument("scene", type=existing_file, help="scene JSON file")
    render.add_argument(
        "--out", type=Path, default=None, help="folder for the files (default: beside the scene)"
    )
    render.set_defaults(func=run_render)


CASE_FOLDER_HELP = (
    'A case folder holds index.json (format_version 1, generator, split "test", total_objects, and per '
    "case: name, file, kind, objects, seed, attempts), one scene JSON per case (objects with their "
    "centre-of-mass poses; an object is a random-URDF id, a package mesh, a procedural block, or a "
    'user\'s file {"urdf": PATH} / {"mesh": PATH} relative to the scene, pinned by "sha256") and '
    "objects/ with copies of the object files."
)


def _register_cases(actions: Any) -> None:
    cases = actions.add_parser(
        "cases",
        help="build a case folder from your own objects (for `adqn eval --cases DIR`)",
        description="Drop your objects (URDFs or OBJ meshes) into the simulated workspace, let them settle, "
        "keep only cases that hold every object asked for, fit the 85 mm jaws and where the heuristic "
        "picks at least one object, and write the folder that `adqn eval --cases DIR` runs (each "
        "DIR/case-*.json also loads with `adqn pick-loop --scene`). " + CASE_FOLDER_HELP,
    )
    cases.add_argument(
        "--objects",
        type=Path,
        nargs="+",
        required=True,
        metavar="DIR|FILE",
        help="object files (.urdf, .obj) or folders of them (a folder's URDFs, or its meshes if it has none)",
    )
    cases.add_argument(
        "--kind",
        choices=["clutter", "adhesive", "stack", "packed"],
        default="clutter",
        help="clutter: your objects dropped in a pile; adhesive/stack: rows or stacks of blocks, topped up "
        "with your objects; packed is not built from files (its tray boxes are generated)",
    )
    cases.add_argument("--n", type=int, default=5, help="number of cases (default 5)")
    cases.add_argument("--per-case", type=int, default=5, help="objects per case (default 5)")
    cases.add_argument("--scale", type=float, default=1.0, help="scale applied to every object (default 1)")
    cases.add_argument("--seed", type=int, default=50_000, help="first seed; case i tries seed + 1000 i + k")
    cases.add_argument("--out", type=Path, required=True, help="the case folder to write")
    cases.set_defaults(func=run_cases)


def run_cases(args: argparse.Namespace) -> int:
    """Build a case folder from the user's objects."""
    from adqn.cli.main import UserError
    from adqn.eval.cases import CaseError
    from adqn.eval.object_cases import build_object_cases
    from adqn.sim.objects import SceneError

    if args.kind == "packed":
        raise UserError(
            "--kind packed builds its tray of generated boxes and does not take --objects: use clutter, "
            "adhesive or stack (the packed suite is `adqn eval --suite packed`)"
        )
    if not args.scale > 0:
        raise UserError(f"--scale must be positive, got {args.scale}")
    command = f"adqn sim cases --kind {args.kind} --n {args.n} --per-case {args.per_case} --seed {args.seed}"
    try:
        index = build_object_cases(
            args.objects,
            args.out,
            kind=args.kind,
            cases=args.n,
            objects=args.per_case,
            scale=args.scale,
            seed=args.seed,
            command=command,
        )
    except (CaseError, SceneError) as err:
        raise UserError(str(err)) from err
    print(f"wrote {len(index.cases)} cases, {index.total_objects} objects, to {args.out}; run them with")
    print(f"  adqn eval --cases {args.out} --method heuristic --out runs/eval-objects")
    return 0


def run_scene(args: argparse.Namespace) -> int:
    """Generate and save one scene."""
    from adqn.sim.arrangements import generate_scene_file

    path = generate_scene_file(
        seed=args.seed,
        objects=args.objects,
        kind=args.kind,
        split=args.split,
        out=args.out,
        library=args.library,
    )
    print(f"wrote {path}")
    return 0


def run_render(args: argparse.Namespace) -> int:
    """Render every configured camera and the heightmaps of a scene."""
    import json
    import logging

    from adqn.client import view_meta
    from adqn.perception.grid import HeightmapSpec
    from adqn.perception.heightmap import make_heightmaps
    from adqn.sim.env import SimEnv
    from adqn.sim.scene import Scene
    from adqn.viz import DEPTH_SCALE, depth_preview, heightmap_image, write_depth_png, write_png
    from hardware.config import CellConfig

    log = logging.getLogger(__name__)
    scene = Scene.load(args.scene)
    out: Path = args.out or args.scene.with_suffix("")
    out.mkdir(parents=True, exist_ok=True)
    config = CellConfig()
    names = tuple(cam.name for cam in config.cameras)
    env = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), cameras=names)
    written: list[Path] = []
    try:
        env.reset(scene=scene)
        frames = env.capture()
        for frame in frames:
            meta = {**view_meta(frame), "depth_scale": DEPTH_SCALE}
            meta_path = out / f"{frame.camera}_meta.json"
            meta_path.write_text(json.dumps(meta, indent=2) + "\n")
            written += [
                write_png(out / f"{frame.camera}_color.png", frame.color),
                write_depth_png(out / f"{frame.camera}_depth.png", frame.depth, depth_scale=DEPTH_SCALE),
                meta_path,
                write_png(out / f"{frame.camera}_depth_preview.png", depth_preview(frame.depth)),
            ]
        fixed = [f for f in frames if config.camera(f.camera).mount == "fixed"]
        heightmaps = make_heightmaps(fixed, env.spec)
        written.append(write_png(out / "heightmaps.png", heightmap_image(heightmaps)))
    finally:
        env.close()
    for path in written:
        log.info("wrote %s", path)
    cameras = ", ".join(frame.camera for frame in frames)
    print(f"wrote {len(written)} files to {out} (cameras: {cameras}); post a view to `adqn serve` with")
    first = frames[0].camera
    print(
        f"  curl -F color=@{out / f'{first}_color.png'} -F depth=@{out / f'{first}_depth.png'} "
        f'-F "meta=<{out / f"{first}_meta.json"}" http://127.0.0.1:8000/v1/grasps'
    )
    return 0
