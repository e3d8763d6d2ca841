"""Known answers for the evaluation's collision and reach counting (``evaluate_pairs``) and the
default map resolving from an installed package."""
import os
import subprocess
import sys

import numpy as np
import pytest

from gmd_ros import evaluate
from gmd_ros.maps import OccupancyGrid, SignedDistanceField
from gmd_ros.types import MotionResult, Pose2D, Status


@pytest.fixture(scope="module")
def sdf():
    """6 x 6 m (origin (-3, -3)) with a 1 m box at x 0.5..1.5, y -0.5..0.5, inflated 0.25 m."""
    a = np.zeros((120, 120), np.int8)
    a[50:70, 70:90] = 100
    return SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.05, Pose2D(-3, -3, 0)), inflation=0.25)


def line(a, b, n=40, bow=0.0):
    """(n, 3) root from ``a`` to ``b`` (map xy), bowing sideways by ``bow`` metres."""
    s = np.linspace(0, 1, n)[:, None]
    xy = (1 - s) * np.asarray(a) + s * np.asarray(b)
    xy[:, 1] += bow * np.sin(np.pi * s[:, 0])
    return np.concatenate([xy, np.zeros((n, 1))], 1).astype(np.float32)


class ScriptedPlanner:
    """Answers the k-th request (seed = seed0 + k) with the k-th scripted (status, root); the
    thing under test is the counting, so the plans are given, not sampled."""

    def __init__(self, script):
        self.script = script

    def plan(self, request, sdf=None):
        status, root = self.script[request.seed](request)
        return MotionResult(status, status.name, root=root, joints=np.zeros((len(root), 22, 3), np.float32))


def test_collisions_reach_and_ok_are_counted_as_defined(sdf):
    start, goal = Pose2D(-1.0, 0.0, 0.0), Pose2D(2.5, 0.0, 0.0)
    a, b = (start.x, start.y), (goal.x, goal.y)
    script = [
        lambda r: (Status.OK, line(a, b, bow=1.6)),                    # clear, reaches the goal
        lambda r: (Status.OK, line(a, b)),                             # straight through the box
        lambda r: (Status.OK, line(a, (2.5, 0.5), bow=1.6)),           # clear, ends 0.5 m off
        lambda r: (Status.NO_VALID_PLAN, np.zeros((0, 3), np.float32)),  # no trajectory at all
        lambda r: (Status.OK, line(a, (2.5, 0.15), bow=1.6)),          # 0.15 m off: within 0.2 m
    ]
    res = evaluate.evaluate_pairs(ScriptedPlanner(script), sdf, [(start, goal)] * 5, candidates=1,
                                  duration=2.0, seed=0, tol=0.2)
    rows = res["rows"]
    assert [r["collided"] for r in rows] == [False, True, False, False, False]
    assert [r["reached"] for r in rows] == [True, True, False, False, True]
    assert [r["status"] for r in rows] == ["OK", "OK", "OK", "NO_VALID_PLAN", "OK"]
    assert rows[2]["goal_error"] == pytest.approx(0.5, abs=1e-5)
    assert rows[3]["goal_error"] == float("inf") and np.isnan(rows[3]["min_clearance"])
    assert rows[1]["min_clearance"] < -0.5 and rows[0]["min_clearance"] > 0.1
    assert res["pairs"] == 5 and res["collisions"] == 1
    assert res["reached_share"] == pytest.approx(3 / 5) and res["ok_share"] == pytest.approx(4 / 5)
    assert res["median_goal_error"] == pytest.approx(0.15, abs=1e-5)  # of 0, 0, 0.15, 0.5, inf


def test_touching_the_inflated_obstacle_counts_as_a_collision(sdf):
    """The counting's threshold: a root point with inflated clearance <= 0 is a collision."""
    start, goal = Pose2D(-1.0, 0.75, 0.0), Pose2D(2.5, 0.75, 0.0)  # 0.25 m above the box: clearance 0
    script = [lambda r: (Status.OK, line((start.x, start.y), (goal.x, goal.y)))]
    res = evaluate.evaluate_pairs(ScriptedPlanner(script), sdf, [(start, goal)], 1, 2.0, 0)
    assert res["rows"][0]["min_clearance"] == pytest.approx(0.0, abs=0.03)
    shifted = [lambda r: (Status.OK, line((start.x, 0.9), (goal.x, 0.9)))]
    clear = evaluate.evaluate_pairs(ScriptedPlanner(shifted), sdf, [(start, goal)], 1, 2.0, 0)
    assert clear["collisions"] == 0 and clear["rows"][0]["min_clearance"] == pytest.approx(0.15, abs=0.03)
    inside = [lambda r: (Status.OK, line((start.x, 0.6), (goal.x, 0.6)))]
    assert evaluate.evaluate_pairs(ScriptedPlanner(inside), sdf, [(start, goal)], 1, 2.0, 0)["collisions"] == 1


def test_default_map_resolves_from_an_installed_package(tmp_path):
    """Outside a checkout the default map is the install's share/gmd_ros/maps copy."""
    top = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    site = tmp_path / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    site.mkdir(parents=True)
    os.symlink(os.path.join(top, "gmd_ros"), site / "gmd_ros")
    share = tmp_path / "share" / "gmd_ros" / "maps"
    share.mkdir(parents=True)
    (share / "tb3_sandbox.yaml").write_text("image: tb3_sandbox.pgm\n")
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", "import gmd_ros.evaluate as e; print(e.DEFAULT_MAP)"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(share / "tb3_sandbox.yaml")
    assert os.path.exists(evaluate.DEFAULT_MAP)  # and from this checkout its own copy
