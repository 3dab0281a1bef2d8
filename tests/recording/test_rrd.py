"""A recorded pick loop as a Rerun recording: written live, read back by rerun-sdk, converted from folders."""

from __future__ import annotations

import argparse
import json
import re
import shutil
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rerun.chunk import RrdReader

from adqn.cli import pick_loop
from adqn.recording.convert import convert_record

CAMERAS = ("overhead", "oblique")  # the simulated cell's two fixed D435s
PER_OBSERVATION = [
    *(f"/base/cameras/{name}/{image}" for name in CAMERAS for image in ("color", "depth")),
    "/heightmap/color",
    "/heightmap/height",
    "/heightmap/actions",
    "/base/heightmap",
]


def run_pick_loop(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="adqn")
    pick_loop.register(parser.add_subparsers())
    args = parser.parse_args(["pick-loop", *argv, "--quiet"])
    return int(args.func(args))


def batches(rrd: Path) -> dict[str, list[Any]]:
    """Every entity's record batches on the timelines, as rerun-sdk reads the file back (static data,
    such as the joints' names, left out)."""
    found: dict[str, list[Any]] = {}
    for chunk in RrdReader(rrd).stream().collect().stream():
        if chunk.is_static:
            continue
        found.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return found


def rows_with(entity_batches: list[Any], column: str) -> list[Any]:
    """The values of ``column`` (with their cycle) in the rows that hold it, in cycle order."""
    rows = []
    for batch in entity_batches:
        if column in batch.schema.names:
            rows += zip(batch.column("cycle").to_pylist(), batch.column(column).to_pylist(), strict=True)
    return sorted(rows, key=lambda row: row[0])


def row_counts(found: dict[str, list[Any]]) -> Counter[str]:
    return Counter({entity: sum(b.num_rows for b in bs) for entity, bs in found.items()})


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    record = tmp_path_factory.mktemp("pick") / "record"
    argv = ["--objects", "3", "--seed", "1", "--agent", "heuristic", "--record", str(record)]
    assert run_pick_loop([*argv, "--report", str(record.parent / "report" / "run.json")]) == 0
    return record


def test_a_recorded_three_object_pick_loop_reads_back_with_every_cycle(recorded: Path) -> None:
    cycles = [json.loads(line) for line in (recorded / "cycles.jsonl").read_text().splitlines()]
    observed = [
        c["index"] for c in cycles if (recorded / f"cycle_{c['index']:04d}" / "frames.json").is_file()
    ]
    acted = [c for c in cycles if c["action"] is not None]
    assert len(acted) >= 2 and len(observed) == len(cycles) >= 4  # picks, then two clear observations
    found = batches(recorded / "run.rrd")
    for entity in PER_OBSERVATION:  # one frame per observation, on the cycle it was seen in
        image = "EncodedImage:blob" if entity.endswith("color") and "cameras" in entity else None
        column = image or next(
            n for n in found[entity][0].schema.names if n.endswith((":buffer", ":positions"))
        )
        assert [cycle for cycle, _ in rows_with(found[entity], column)] == observed, entity
    # The chosen action is the gripper pose in the base frame, exactly where cycle.json says.
    poses = rows_with(found["/base/action"], "Transform3D:translation")
    assert [cycle for cycle, _ in poses] == [c["index"] for c in acted]
    for (_, translation), cycle in zip(poses, acted, strict=True):
        assert np.allclose(translation[0], cycle["action"]["position"], atol=1e-6)
    assert rows_with(found["/base/action/gripper"], "Boxes3D:centers")
    # The phase timeline: every phase of every cycle, each cycle's outcome once.
    phases = rows_with(found["/timeline/phase"], "TextLog:text")
    assert len(phases) == sum(len(c["phases"]) for c in cycles)
    assert [text for _, (text,) in phases][: len(cycles[0]["phases"])] == [
        f"{p['name']} ({p['kind']}, {p['duration_s']:.3f} s)" for p in cycles[0]["phases"]
    ]
    outcomes = [text for _, (text,) in rows_with(found["/timeline/outcome"], "TextLog:text")]
    assert [text.split(": ")[1].split(",")[0] for text in outcomes] == [c["outcome"] for c in cycles]
    # The arm's joint states through every motion: 7 joints, on the cell's clock, within the Rizon 4's range.
    joints = [values for _, values in rows_with(found["/arm/joints"], "Scalars:scalars")]
    assert len(joints) > 10 * len(acted) and all(len(q) == 7 for q in joints)
    assert np.abs(np.asarray(joints)).max() < np.pi
    assert "/heightmap/grasp_q" not in found  # the heuristic computes no Q maps


def test_converting_the_folder_gives_the_same_recording_and_an_older_folder_converts_too(
    recorded: Path, tmp_path: Path
) -> None:
    live = row_counts(batches(recorded / "run.rrd"))
    assert row_counts(batches(convert_record(recorded, out=tmp_path / "again.rrd"))) == live
    older = tmp_path / "older"
    shutil.copytree(recorded, older)
    (older / "run.rrd").unlink()
    for extra in [*older.glob("cycle_*/joints.npz"), *older.glob("cycle_*/q_maps.npz")]:
        extra.unlink()  # what CycleRecorder alone wrote before runs were recorded live
    converted = row_counts(batches(convert_record(older)))
    assert converted == live - Counter({"/arm/joints": live["/arm/joints"]})
    assert (older / "run.rrd").is_file()


def test_a_model_s_q_maps_of_the_chosen_rotation_are_recorded(tmp_path: Path) -> None:
    record = tmp_path / "record"
    argv = ["--objects", "3", "--seed", "1", "--model", "models/adqn.onnx", "--max-actions", "1"]
    assert run_pick_loop([*argv, "--record", str(record)]) == 0
    cycle = json.loads((record / "cycle_0000" / "cycle.json").read_text())
    action = cycle["action"]
    with np.load(record / "cycle_0000" / "q_maps.npz") as q:
        assert int(q["rotation"]) == action["rotation"]
        # The executed action's score is its Q value on the saved map of its primitive.
        assert q[f"{action['primitive']}_q"][tuple(action["pixel"])] == pytest.approx(action["score"])
    found = batches(record / "run.rrd")
    for name in ("/heightmap/grasp_q", "/heightmap/shift_q"):
        assert [c for c, _ in rows_with(found[name], "Image:buffer")] == [0]


def test_the_pick_loop_summary_links_its_pictures(recorded: Path) -> None:
    summary = recorded.parent / "report" / "run.md"
    links = re.findall(r"!\[[^]]+\]\(([^)]+)\)", summary.read_text())
    assert links == ["run-timeline.png", "run-rate.png"]
    assert all((summary.parent / link).stat().st_size > 0 for link in links)
