"""Shared test setup.

ROS tests need the built interfaces (scripts/setup.sh, then `. ./env.sh`). Under `make test`
(GMD_ROS_REQUIRE_ROS=1) a missing build is an error; elsewhere those tests skip with the reason,
so the core library can be tested in a pure-Python environment.

Fixtures several test files use: ``ros_context`` and ``box_sdf``; the shared helpers are in
harness.py and tiny_models.py (test/README.md).
"""
import os
import random

import pytest

# Keep this test session's DDS traffic to itself and to this machine: a domain of its own, and
# under pytest-xdist (`make test` runs 2 workers) one per worker.
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
_RUN = os.environ.get("PYTEST_XDIST_TESTRUNUID", str(os.getpid()))
os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(_RUN).randint(1, 90) + int(_WORKER.lstrip("gw") or 0)))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
# Convolutions on the AVX2 kernels of oneDNN on every x86 CPU (set before torch loads them): its
# AVX-512 kernels round differently, and the recorded outputs (test/data/golden_tiny.npz) are
# compared to 1e-6 (scripts/golden.py sets the same when it records).
os.environ.setdefault("ONEDNN_MAX_CPU_ISA", "AVX2")

import torch  # noqa: E402  (after the oneDNN setting)

# One intra-op thread: the 2 cores are shared with the node processes some tests start, and two
# threads make the tiny models' small operations slower, not faster.
TORCH_THREADS = 1
torch.set_num_threads(TORCH_THREADS)


def _ros_import_error():
    try:
        import rclpy  # noqa: F401
        from gmd_ros.srv import GenerateMotion  # noqa: F401
    except Exception as exc:  # ImportError, or a missing typesupport library
        return f"{type(exc).__name__}: {exc}"
    return None


ROS_ERROR = _ros_import_error()


def pytest_collection_modifyitems(config, items):
    if ROS_ERROR is None:
        return
    if os.environ.get("GMD_ROS_REQUIRE_ROS") == "1":
        raise pytest.UsageError(f"the ROS interfaces are required but do not import: {ROS_ERROR}")
    skip = pytest.mark.skip(reason=f"ROS interfaces not built ({ROS_ERROR}); run scripts/setup.sh")
    for item in items:
        if "ros" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(autouse=True)
def _torch_threads():
    """Each test starts with TORCH_THREADS; a node built in the test process sets its own
    ``threads`` parameter process-wide, and would otherwise leave it to every later test."""
    torch.set_num_threads(TORCH_THREADS)


@pytest.fixture
def ros_context():
    """A private rclpy context, shut down after the test."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    # rmw_fastrtps makes a context's DDS participant with its first node and destroys it with its
    # last; Fast DDS 3.2 can deadlock destroying a participant while discovery data arrives, as
    # it does just after the participant was made.  This node keeps one participant for the whole
    # test, so a test that builds nodes that fail at start-up does not make and destroy several.
    keeper = rclpy.create_node("test_context_keeper", context=ctx)
    yield ctx
    keeper.destroy_node()
    ctx.try_shutdown()


@pytest.fixture(scope="module")
def box_sdf():
    """A 6 x 6 m map (origin (-3, -3)) with a 1 m box at x 0.5..1.5, y -0.5..0.5, inflated 0.25 m."""
    from harness import box_field

    return box_field()
