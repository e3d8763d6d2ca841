"""The planner's outputs do not drift: 21 fixed-seed requests with the tiny models give the root,
joints, status and costs recorded in ``test/data/golden_tiny.npz`` (``scripts/golden.py record``);
the two ``*_body`` cases plan on the map with the whole-body check on.

A change that alters behaviour on purpose re-records the file and says so in its commit."""
import importlib.util
import os
import sys

import pytest
from harness import TOP


@pytest.fixture(scope="module")
def golden():
    spec = importlib.util.spec_from_file_location("golden", os.path.join(TOP, "scripts", "golden.py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules["golden"] = module  # dataclasses resolve the module's annotations through sys.modules
    spec.loader.exec_module(module)
    return module


def test_golden_requests_give_the_recorded_outputs(golden):
    before = golden.load(golden.TINY_FILE)
    assert len(before) == 21
    rows = golden.compare(before, golden.run_cases("tiny"))
    changed = [(name, sb, sa) for name, sb, sa, _ in rows if sb != sa]
    assert not changed, changed
    worst = max(rows, key=lambda r: r[3])
    assert worst[3] <= 1e-6, f"{worst[0]}: max abs difference {worst[3]:.3g}"


def test_golden_cases_cover_the_planner(golden):
    """The recorded set holds plans that succeed, fail and segment (a check of the file itself)."""
    before = golden.load(golden.TINY_FILE)
    statuses = {name: int(r["status"]) for name, r in before.items()}
    assert sum(s == 0 for s in statuses.values()) >= 12
    assert statuses["start_occupied"] == 6 and statuses["single_stage"] == 8
    assert statuses["goal_map_body"] == 0 and statuses["keyframes_map_body"] == 0  # whole body clear
    assert "min_body_clearance" in set(before["goal_map_body"]["cost_keys"])
    # segments share their join frames; the map goal's duration comes from its route and its turn at the goal
    assert len(before["long_goal_segments"]["root"]) == 154 and len(before["goal_map"]["root"]) == 110
