"""launch/bringup.launch.py lifecycle: the launch exits, with exit code 1, when gmd_planner fails to
start, stopping the map publisher it started; rviz:=true without rviz2 starts nothing.

The whole launch runs where launch and launch_ros are installed (there are no PyPI wheels for
them; skipped with the reason elsewhere); the exit handler is checked everywhere."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros

HERE = os.path.dirname(os.path.abspath(__file__))
TOP = os.path.dirname(os.path.dirname(HERE))
LAUNCH_FILE = os.path.join(TOP, "launch", "bringup.launch.py")

# The launch file run by launch's own LaunchService (what `ros2 launch` does), arguments from argv.
RUNNER = """
import sys
from launch import LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
service = LaunchService()
args = [tuple(a.split(":=", 1)) for a in sys.argv[2:]]
service.include_launch_description(IncludeLaunchDescription(PythonLaunchDescriptionSource(sys.argv[1]),
                                                            launch_arguments=args))
sys.exit(service.run())
"""


def _launch_missing():
    code = "import launch, launch_ros.actions; launch.LaunchService; import ament_index_python"
    r = subprocess.run([sys.executable, "-c", code], cwd=HERE, capture_output=True, text=True)
    if r.returncode != 0:
        return r.stderr.strip().splitlines()[-1] if r.stderr.strip() else "import failed"
    r = subprocess.run([sys.executable, "-c", "from ament_index_python.packages import get_package_prefix as g;"
                        "g('gmd_ros')"], cwd=HERE, capture_output=True, text=True)
    if r.returncode != 0:
        return "the gmd_ros package is not in the ament index (run scripts/setup.sh and . ./env.sh)"
    return None


MISSING = _launch_missing()
needs_launch = pytest.mark.skipif(MISSING is not None,
                                  reason=f"launch / launch_ros are not installed here ({MISSING}); no PyPI wheels")


def test_a_required_process_exiting_non_zero_fails_the_launch():
    """The on_exit handler of gmd_planner and the map publisher raises for a non-zero exit code:
    launch's LaunchService then shuts down and returns 1 (it returns 0 after a plain Shutdown)."""
    import importlib.util
    import types

    spec = importlib.util.spec_from_file_location("bringup_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # launch itself is imported only when the description is built
    on_exit = module.required_exited("gmd_planner")
    for code in (1, -15):
        with pytest.raises(RuntimeError, match=f"gmd_planner exited with code {code}"):
            on_exit(types.SimpleNamespace(returncode=code), None)
    if MISSING is None:
        from launch.actions import Shutdown

        [action] = on_exit(types.SimpleNamespace(returncode=0), None)
        assert isinstance(action, Shutdown)


def run_launch(*args, timeout=120):
    env = dict(os.environ)
    env["PYTHONPATH"] = TOP + os.pathsep + env.get("PYTHONPATH", "")  # the planner runs this checkout
    env.setdefault("OMP_NUM_THREADS", "1")
    return subprocess.run([sys.executable, "-c", RUNNER, LAUNCH_FILE, *args], cwd=HERE, env=env,
                          capture_output=True, text=True, timeout=timeout)


@needs_launch
def test_launch_exits_when_the_planner_fails_to_start():
    r = run_launch("trajectory_model:=/nonexistent/trajectory.safetensors",
                   f"map:={os.path.join(TOP, 'maps', 'tb3_sandbox.yaml')}")
    out = r.stdout + r.stderr
    assert "failed to start: model checkpoint /nonexistent/trajectory.safetensors not found" in out, out[-3000:]
    assert "[map_server]: published" in out, out[-3000:]  # the map publisher was running ...
    assert "gmd_planner exited with code 1" in out, out[-3000:]
    assert "sending signal 'SIGINT' to process[map_publisher-2]" in out, out[-3000:]  # ... and was stopped
    assert r.returncode == 1, out[-3000:]


@needs_launch
def test_launch_with_a_bad_parameter_exits_naming_it(tmp_path):
    params = tmp_path / "bad.yaml"
    params.write_text("gmd_planner:\n  ros__parameters:\n    unknown_policy: maybe\n")
    r = run_launch(f"params_file:={params}")
    out = r.stdout + r.stderr
    assert "failed to start: parameter unknown_policy: 'maybe' is not one of obstacle, free" in out, out[-3000:]
    assert "gmd_planner exited with code 1" in out and r.returncode == 1, out[-3000:]


@needs_launch
def test_rviz_without_rviz2_starts_nothing():
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        get_package_prefix("rviz2")
        pytest.skip("rviz2 is installed here")
    except PackageNotFoundError:
        pass
    r = run_launch("rviz:=true", timeout=60)
    out = r.stdout + r.stderr
    assert r.returncode != 0
    assert "the rviz2 package is not installed" in out, out[-3000:]
    assert "process started" not in out, out[-3000:]  # no planner left behind


def test_launch_file_is_importable():
    try:
        import launch  # noqa: F401
        import launch_ros  # noqa: F401
    except ImportError as exc:
        pytest.skip(f"launch / launch_ros are not installed here ({exc}); no PyPI wheels exist")
    import importlib.util

    spec = importlib.util.spec_from_file_location("bringup", os.path.join(TOP, "launch", "bringup.launch.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert hasattr(module, "generate_launch_description")
