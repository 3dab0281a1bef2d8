"""The packed suite: deterministic from its seeds, versioned, and packed (at most a third graspable)."""

from __future__ import annotations

import statistics

from adqn.eval.build_packed import graspable_at_start
from adqn.eval.cases import CASES_DIR, PACKED_CASES_DIR, VALIDATION_CASES_DIR, load_cases, read_index
from adqn.sim.packed import make_packed_scene


def test_the_packed_builder_is_deterministic_for_a_seed() -> None:
    first, again, other = make_packed_scene(7), make_packed_scene(7), make_packed_scene(8)
    assert first.to_json() == again.to_json()
    assert first.to_json() != other.to_json()
    assert first.tray is not None


def test_the_committed_suite_is_packed_and_loads_as_test_cases() -> None:
    index = read_index(PACKED_CASES_DIR)
    assert len(index.cases) >= 30
    assert index.split == "test"
    counts = [entry.graspable_at_start for entry in index.cases]
    assert all(count is not None for count in counts)
    fractions = [
        count / entry.objects for count, entry in zip(counts, index.cases, strict=True) if count is not None
    ]
    assert max(fractions) <= 1 / 3
    assert statistics.median(fractions) <= 1 / 3
    cases = load_cases(PACKED_CASES_DIR)  # every file valid, test objects only
    assert [case.name for case in cases] == [entry.name for entry in index.cases]


def test_a_committed_case_regenerates_from_its_seed_with_its_recorded_count() -> None:
    entry = read_index(PACKED_CASES_DIR).cases[0]
    scene = load_cases(PACKED_CASES_DIR, names=[entry.name])[0].scene
    rebuilt = make_packed_scene(entry.seed, "test")
    assert [o.spec for o in rebuilt.objects] == [o.spec for o in scene.objects]
    assert graspable_at_start(scene) == entry.graspable_at_start


def test_the_validation_split_is_training_objects_on_seeds_no_test_suite_uses() -> None:
    validation = read_index(VALIDATION_CASES_DIR)
    assert validation.split == "train"
    assert {entry.kind for entry in validation.cases} >= {"clutter", "adhesive", "stack", "packed"}
    suites = (CASES_DIR, PACKED_CASES_DIR)
    test_seeds = {entry.seed for folder in suites for entry in read_index(folder).cases}
    assert test_seeds.isdisjoint(entry.seed for entry in validation.cases)
    cases = load_cases(VALIDATION_CASES_DIR)  # every file valid, training-split objects only
    assert len(cases) == len(validation.cases)
