"""The shared test harness: what the tests under test/ share (test/README.md).

* :class:`RecordingNode`: the real GmdPlannerNode whose ROS callbacks are wrapped so that an
  exception escaping one is recorded (and re-raised) -- the tests assert the list stays empty.
* :class:`NodeHarness`: that node plus client nodes on one PoolExecutor (the node's) in a thread;
  :func:`tiny_planner` / :func:`node_planner` the tiny-model planners it serves.
* messages (:func:`pose`, :func:`motion_request`, :func:`walk_request`, :func:`grid_msg`, ...) and
  what a test reads back from them (:func:`path_xy`, :func:`frame_of`, ...).
* maps (:func:`room_map`, :func:`box_map`, ...) and motions (:func:`walk_joints`, ...) several test
  files build.
* :func:`write_tiny_models` / :func:`start_node_process`: the node as a real process
  (``python -m gmd_ros.ros.node``) on tiny random checkpoints, for load and signal tests; the load
  run itself (:func:`run_load`) is also bench/load.py's.
"""
from __future__ import annotations

import array
import contextlib
import math
import os
import signal
import subprocess
import sys
import threading
import time
import traceback

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))  # test/
TOP = os.path.dirname(HERE)                         # the checkout
DATA = os.path.join(HERE, "data")                   # fixture data

# Cheap tiny-model planner settings: a plan of 0.4-1.5 s with 1-2 candidates takes ~10-30 ms on an
# idle core (~80 ms on the 2 shared, busy cores these tests were sized on).
# Random tiny models put joints anywhere: the node's plumbing is tested with the root-only check.
FAST = {"stage1.steps": 2, "stage2.steps": 1, "imputation.min_t": 0, "selection.goal_tolerance": 50.0,
        "stage1.guidance.dense": False, "stage2.guidance.dense": False, "stage1.cfg": 1.0, "stage2.cfg": 1.0,
        "selection.whole_body": False}
# The node tests' planner (test/ros/): a few more steps than FAST, the guidance of the defaults.
NODE = {"stage1.steps": 6, "stage2.steps": 4, "imputation.min_t": 0, "selection.goal_tolerance": 50.0,
        "selection.whole_body": False}
# The 30 parameters the node declares (ros/test_node_params.py checks the node's, ros/test_params.py the
# rule table's).
PARAMETERS = {
    "trajectory_model", "motion_model", "device", "torch_threads", "robot", "map_frame", "static_frames",
    "require_map", "occupied_threshold", "unknown_policy", "body_radius", "planner_config", "default_text",
    "default_duration", "default_candidates", "start_x", "start_y", "start_yaw", "max_queue", "plan_timeout",
    "max_map_cells", "publish_sdf", "playback", "replan_rate",
    "planner.stage1.steps", "planner.stage2.steps", "planner.stage1.guidance.scale", "planner.stage2.guidance.scale",
    "planner.limits.max_candidates", "planner.limits.long_goals"}
CALLBACKS = ("_on_map", "_on_service", "_on_action", "_on_goal_pose", "_on_initial_pose", "_on_playback")


def tiny_planner(overrides=None, base=FAST):
    """A tiny-model planner with the ``base`` settings (FAST) and ``overrides`` (dotted names)."""
    from tiny_models import tiny_motion_model, tiny_trajectory_model

    from gmd_ros.planner import Planner, PlannerSettings

    settings = PlannerSettings().updated({**base, **(overrides or {})})
    return Planner(tiny_trajectory_model(), tiny_motion_model(), settings)


def node_planner(overrides=None):
    """The node tests' tiny-model planner: the NODE settings and ``overrides`` (dotted names)."""
    return tiny_planner(overrides, NODE)


def make_recording_node_class():
    from gmd_ros.ros.node import GmdPlannerNode

    class RecordingNode(GmdPlannerNode):
        """GmdPlannerNode with every ROS callback wrapped: escapes are recorded, map calls counted."""

        def __init__(self, *a, **kw):
            self.escaped: list = []
            self.map_calls = 0
            self.map_seconds: list = []
            self.error_logs: list = []
            super().__init__(*a, **kw)
            logger = super().get_logger()
            outer = self

            class _Log:  # records error/warning lines, forwards everything
                def __getattr__(self, name):
                    return getattr(logger, name)

                def error(self, msg, *a, **kw):
                    outer.error_logs.append(str(msg))
                    return logger.error(msg, *a, **kw)

                def warning(self, msg, *a, **kw):
                    outer.error_logs.append(str(msg))
                    return logger.warning(msg, *a, **kw)

            self._recording_logger = _Log()

        def get_logger(self):
            return getattr(self, "_recording_logger", None) or super().get_logger()

        def _guard(self, name, *args):
            try:
                return getattr(super(), name)(*args)
            except BaseException as exc:  # noqa: BLE001
                self.escaped.append((name, f"{type(exc).__name__}: {exc}", traceback.format_exc()))
                raise

        def _on_map(self, msg):
            t0 = time.perf_counter()
            try:
                return self._guard("_on_map", msg)
            finally:
                self.map_seconds.append(time.perf_counter() - t0)
                self.map_calls += 1

        def _on_service(self, request, response):
            return self._guard("_on_service", request, response)

        def _on_action(self, goal_handle):
            return self._guard("_on_action", goal_handle)

        def _on_goal_pose(self, msg):
            return self._guard("_on_goal_pose", msg)

        def _on_initial_pose(self, msg):
            return self._guard("_on_initial_pose", msg)

        def _on_playback(self):
            return self._guard("_on_playback")

    return RecordingNode


class NodeHarness:
    """A RecordingNode and a client node spinning on the node's executor (PoolExecutor) in a thread."""

    _count = 0

    def __init__(self, ctx, planner, params=None, threads=6, namespace=None):
        import rclpy
        from rclpy.parameter import Parameter

        from gmd_ros.ros.executor import PoolExecutor

        overrides = [Parameter(k, value=v) for k, v in (params or {}).items()]
        NodeHarness._count += 1
        # Each harness in a namespace of its own: latched maps of another harness never reach it.
        self.namespace = namespace or f"/rel{os.getpid()}_{NodeHarness._count}"
        self.ctx = ctx
        self.node = make_recording_node_class()(planner=planner, context=ctx, parameter_overrides=overrides,
                                                namespace=self.namespace)
        self.client = rclpy.create_node("gmd_reliability_client", context=ctx, namespace=self.namespace)
        self.executor = PoolExecutor(num_threads=threads, context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client)
        self.spin_error: list = []
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()
        self._cli = None
        self._map_pub = None

    def _spin(self):
        try:
            self.executor.spin()
        except BaseException as exc:  # noqa: BLE001 -- recorded: the tests assert none
            self.spin_error.append(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")

    @staticmethod
    def wait_for(predicate, timeout=30.0, period=0.01):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            time.sleep(period)
        return bool(predicate())

    def call(self, request, timeout=60.0):
        from gmd_ros.srv import GenerateMotion

        if self._cli is None:
            self._cli = self.client.create_client(GenerateMotion, "generate_motion")
            assert self._cli.wait_for_service(timeout_sec=10.0)
        fut = self._cli.call_async(request)
        assert self.wait_for(fut.done, timeout, 0.002), "no response from generate_motion (lost response)"
        return fut.result()

    def publish_map(self, msg, timeout=30.0):
        """Publish on 'map' and wait until the node's map callback has run for it."""
        from nav_msgs.msg import OccupancyGrid

        from gmd_ros.ros.outputs import LATCHED

        if self._map_pub is None:
            self._map_pub = self.client.create_publisher(OccupancyGrid, "map", LATCHED)
            assert self.wait_for(lambda: self._map_pub.get_subscription_count() > 0, 10.0)
        before = self.node.map_calls
        t0 = time.perf_counter()
        self._map_pub.publish(msg)
        assert self.wait_for(lambda: self.node.map_calls > before, timeout, 0.002), "the map never arrived"
        return time.perf_counter() - t0

    def alive(self) -> bool:
        return self.thread.is_alive() and not self.spin_error and self.node._worker._thread.is_alive()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.client.destroy_node()
        self.thread.join(5.0)


@contextlib.contextmanager
def serving(ctx, params, planner=None):
    """A NodeHarness on a tiny planner; on exit, no callback may have let an exception escape."""
    h = NodeHarness(ctx, planner or tiny_planner(), params)
    try:
        yield h
        assert not h.node.escaped, h.node.escaped
    finally:
        h.close()


# ------------------------------------------------------------------------------------ messages
def pose(x, y, yaw=0.0, frame="map"):
    from geometry_msgs.msg import PoseStamped

    p = PoseStamped()
    p.header.frame_id = frame
    p.pose.position.x, p.pose.position.y = float(x), float(y)
    p.pose.orientation.z, p.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return p


def motion_request(goal=(1.0, 0.3), keyframes=(), start=(0.0, 0.0), duration=1.5, seed=3, text="a person walks",
                   candidates=1):
    from gmd_ros.msg import Keyframe
    from gmd_ros.srv import GenerateMotion

    req = GenerateMotion.Request(text=text, duration=float(duration), num_candidates=candidates, seed=seed)
    req.use_start, req.start = True, pose(*start)
    if goal is not None:
        req.use_goal, req.goal = True, pose(*goal)
    req.keyframes = [Keyframe(time_from_start=float(t), x=float(x), y=float(y)) for t, x, y in keyframes]
    return req


def walk_request(goal=(1.5, 0.5), duration=4.0, candidates=2, **kw):
    """:func:`motion_request` at the node tests' defaults: a 4 s walk to (1.5, 0.5), the best of 2."""
    return motion_request(goal=goal, duration=duration, candidates=candidates, **kw)


def action_server_ready(client, timeout: float = 10.0, settle: float = 0.3) -> bool:
    """``client.wait_for_server``, then ``settle`` seconds: the client sees the server's request
    readers before the server has matched the client's response readers, and a goal sent in that
    gap can lose its acceptance."""
    if not client.wait_for_server(timeout_sec=timeout):
        return False
    time.sleep(settle)
    return True


def action_goal(req):
    """The plan_motion goal with the fields of a GenerateMotion service request."""
    from gmd_ros.action import GenerateMotion as GenerateMotionAction

    goal = GenerateMotionAction.Goal()
    for name in GenerateMotionAction.Goal.get_fields_and_field_types():
        setattr(goal, name, getattr(req, name))
    return goal


class Nav2Result:
    """A stand-in for nav2_msgs' ComputePathToPose.Result (nav2_msgs has no PyPI wheel): its fields and
    constants in the releases whose result has no ``error_msg``."""
    NONE, UNKNOWN, START_OUTSIDE_MAP, GOAL_OUTSIDE_MAP, START_OCCUPIED, GOAL_OCCUPIED, TIMEOUT, NO_VALID_PATH = \
        0, 1, 3, 4, 5, 6, 7, 8

    def __init__(self):
        from builtin_interfaces.msg import Duration
        from nav_msgs.msg import Path

        self.path, self.planning_time, self.error_code = Path(), Duration(), 0


class Nav2ResultWithMessage(Nav2Result):
    """:class:`Nav2Result` of the releases with ``error_msg``."""
    INVALID_PLANNER = 301

    def __init__(self):
        super().__init__()
        self.error_msg = ""


def grid_msg(array2d=None, res=0.1, origin=(-4.0, -4.0), frame="map", width=None, height=None, data=None):
    """An OccupancyGrid message; ``data`` (bytes / array.array) overrides ``array2d`` (no copy to lists)."""
    from nav_msgs.msg import OccupancyGrid

    msg = OccupancyGrid()
    msg.header.frame_id = frame
    msg.info.resolution = float(res)
    msg.info.origin.position.x, msg.info.origin.position.y = float(origin[0]), float(origin[1])
    msg.info.origin.orientation.w = 1.0
    if array2d is not None:
        a = np.ascontiguousarray(array2d, dtype=np.int8)
        msg.info.height, msg.info.width = a.shape
        msg.data = array.array("b", a.tobytes())
    if width is not None:
        msg.info.width = width
    if height is not None:
        msg.info.height = height
    if data is not None:
        msg.data = data
    return msg


def box_map(n=80):
    """8 x 8 m free map (0.1 m cells, for ``grid_msg``'s origin (-4, -4)) with a 1 m box obstacle
    at (2, 2) (cells 55..64)."""
    a = np.zeros((n, n), np.int8)
    a[55:65, 55:65] = 100                     # box: x, y in [1.5, 2.5)
    return a


def room_map(n=80, res=0.1):
    """8 x 8 m free map centred on the origin; a 1 m box obstacle at (2, 2) (cells 55..64);
    a walled pocket around (-2, 2): 1.2 m thick walls enclosing a 0.8 m free square."""
    a = box_map(n)
    a[48:72, 8:32] = 100                      # pocket walls: x in [-3.2, -0.8), y in [0.8, 3.2)
    a[56:64, 16:24] = 0                       # the free pocket: x in [-2.4, -1.6), y in [1.6, 2.4)
    return a


def path_xy(path) -> np.ndarray:
    """(T, 2) the positions of a nav_msgs/Path."""
    return np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])


def path_yaw(path) -> np.ndarray:
    """(T,) the yaws of a nav_msgs/Path (its orientations turn about z)."""
    return np.array([2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w) for p in path.poses])


def frame_of(points: np.ndarray, joints: np.ndarray):
    """The frame of ``joints`` (T, 22, 3) whose joints are all of ``points`` (bone end points), or None."""
    for i, frame in enumerate(joints):
        if np.abs(points[:, None] - frame[None]).max(-1).min(-1).max() < 1e-4:
            return i
    return None


# ------------------------------------------------------------------------------------ maps (no ROS)
def box_field():
    """6 x 6 m (origin (-3, -3), 5 cm cells) with a 1 m box at x 0.5..1.5, y -0.5..0.5, inflated 0.25 m."""
    from gmd_ros.maps import OccupancyGrid, SignedDistanceField
    from gmd_ros.types import Pose2D

    a = np.zeros((120, 120), np.int8)
    a[50:70, 70:90] = 100
    return SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.05, Pose2D(-3, -3, 0)), inflation=0.25)


def grid_from_boxes(w_m, h_m, boxes, res=0.05):
    """A walled hall w x h metres (origin 0, 0) with occupied boxes (x0, y0, x1, y1): an OccupancyGrid."""
    from gmd_ros.maps import OccupancyGrid
    from gmd_ros.types import Pose2D

    a = np.zeros((int(h_m / res), int(w_m / res)), np.int8)
    a[:2], a[-2:], a[:, :2], a[:, -2:] = 100, 100, 100, 100
    for x0, y0, x1, y1 in boxes:
        a[int(y0 / res):int(y1 / res), int(x0 / res):int(x1 / res)] = 100
    return OccupancyGrid.from_array(a, res, Pose2D(0.0, 0.0, 0.0))


def rack_hall():
    """An 8 x 5 m hall with a rack from the left wall to x = 5.5 at y = 2.1 .. 2.9 (inflated 0.25 m)."""
    from gmd_ros.maps import SignedDistanceField

    return SignedDistanceField.from_grid(grid_from_boxes(8.0, 5.0, [(0.0, 2.1, 5.5, 2.9)]), inflation=0.25)


def walled_hall():
    """A 10 x 6 m hall with a closed room (walls all round) in its right part (inflated 0.25 m)."""
    from gmd_ros.maps import SignedDistanceField

    boxes = [(6.0, 0.0, 6.15, 6.0)]  # a wall from floor to ceiling: the right part has no door
    return SignedDistanceField.from_grid(grid_from_boxes(10.0, 6.0, boxes), inflation=0.25)


def grid_4x2(value=0):
    """A 4 m x 2 m grid (8 x 4 cells of 0.5 m) at the origin."""
    from gmd_ros.maps import OccupancyGrid
    from gmd_ros.types import Pose2D

    return OccupancyGrid.from_array(np.full((4, 8), value, np.int8), 0.5, Pose2D(0.0, 0.0, 0.0))


# ------------------------------------------------------------------------------------ motions
PLAN = os.path.join(DATA, "plan_walk_40.npz")


def synth_joints(index=0, frames=40):
    """A clean procedural walk (map frame, z up)."""
    from gmd_ros.data.synth import generate_motion
    from gmd_ros.frames import hml_to_ros

    joints, _, _ = generate_motion(0, index)
    return np.asarray(hml_to_ros(joints))[:frames]


def plan_joints():
    """40 frames of a plan of the shipped models (its bone lengths vary, as the model makes them)."""
    with np.load(PLAN) as z:
        return z["joints"].astype(np.float64), z["root"].astype(np.float64)


def procedural_motion(action, segments=None, side=None, style=None, seed=0):
    """A procedural motion of ``action`` (its program's segments replaced by ``segments``), canonical."""
    from gmd_ros.data import synth

    rng = synth.motion_seed(99, seed)
    prog = synth.make_program(rng, action)
    if segments is not None:
        prog.segments = segments
    if style is not None:
        prog.style = style
    j, _ = synth.synthesize(prog, rng)
    return synth.canonicalize(j)


def walk_joints(**kw) -> np.ndarray:
    """(T, 22, 3) the joints of skeleton.example_walk (HumanML3D frame); ``kw`` as example_walk takes them."""
    from gmd_ros.motion import skeleton as sk

    root, rot = sk.example_walk(**kw)
    return sk.forward_kinematics(root, rot)


def stretched_walk(T=60, seed=0):
    """(T, 22, 3) an example walk (HumanML3D frame), and the same walk with its bones stretched by noise."""
    j = np.asarray(walk_joints(frames=T), np.float64)
    rng = np.random.default_rng(seed)
    return j, j + rng.normal(0.0, 0.02, j.shape)


def traj_urdf(robot):
    """The URDF file of a robot config (g1, h1)."""
    from gmd_ros.robots.config import load_robot_config

    return load_robot_config(robot).urdf


# ------------------------------------------------------------------------------------ processes
def write_tiny_models(folder):
    """Tiny random trajectory + motion checkpoints in ``folder``; returns their paths."""
    from tiny_models import tiny_motion_model, tiny_trajectory_model

    from gmd_ros.models.checkpoint import save_model

    traj = save_model(os.path.join(folder, "trajectory.safetensors"), tiny_trajectory_model())
    motion = save_model(os.path.join(folder, "motion.safetensors"), tiny_motion_model())
    return str(traj), str(motion)


def node_command(traj, motion, settings=None, **params):
    """The node's command line: the FAST planner settings and ``settings`` (dotted names) in a
    planner_config file beside the models, ``params`` as ROS parameters; ``traj`` None: the
    embedded default models at the default settings."""
    import yaml

    from gmd_ros.planning.settings import unflatten

    p = {"require_map": False, "playback": False, "publish_sdf": False}
    if traj is not None:
        config = os.path.join(os.path.dirname(traj), "planner_fast.yaml")
        with open(config, "w") as f:
            yaml.safe_dump({"planner": unflatten({**FAST, **(settings or {})})}, f)
        p.update(trajectory_model=traj, motion_model=motion, planner_config=config)
    p.update(params)
    args = [sys.executable, "-m", "gmd_ros.ros.lifecycle", "--ros-args"]
    for k, v in p.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        args += ["-p", f"{k}:={v}"]
    return args


def start_node_process(traj, motion, node_name="gmd_planner", env_extra=None, namespace=None, settings=None,
                       **params):
    """``python -m gmd_ros.ros.node`` on the given checkpoints (:func:`node_command`; output to a file)."""
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")  # 2 shared cores: one torch thread plans fastest
    env["PYTHONUNBUFFERED"] = "1"
    env.update(env_extra or {})
    cmd = node_command(traj, motion, settings, **params)
    if node_name != "gmd_planner":
        cmd += ["-r", f"__node:={node_name}"]
    if namespace:
        cmd += ["-r", f"__ns:={namespace}"]
    # Output goes to files, not pipes: a pipe nobody drains fills up (one log line per BUSY answer)
    # and then blocks the node on its next log write.
    import tempfile

    log = tempfile.NamedTemporaryFile("w+", prefix="gmd_node_", suffix=".log", delete=False)
    proc = subprocess.Popen(cmd, cwd=TOP, env=env, stdout=log, stderr=subprocess.STDOUT, text=True)
    proc.log_path = log.name
    log.close()
    return proc


def node_output(proc) -> str:
    """Everything the node process wrote to stdout/stderr so far."""
    with open(proc.log_path, errors="replace") as f:
        return f.read()


def wait_for_service(node, srv_type, name, proc=None, timeout=60.0):
    """Wait until ``name`` is served (and the process, if given, is still running)."""
    cli = node.create_client(srv_type, name)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"node exited with {proc.returncode}: {node_output(proc)[-3000:]}")
        if cli.wait_for_service(timeout_sec=0.2):
            return cli
    raise TimeoutError(f"service {name} not up within {timeout} s")


class Caller:
    """Call a service from a dedicated client node spun on its own executor thread."""

    def __init__(self, ctx, name="caller", service="generate_motion"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from gmd_ros.srv import GenerateMotion

        self.node = rclpy.create_node(name, context=ctx)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.cli = self.node.create_client(GenerateMotion, service, qos_profile=client_qos())

    def wait(self, timeout=60.0, proc=None):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if proc is not None and proc.poll() is not None:
                raise RuntimeError(f"node exited with {proc.returncode}: {node_output(proc)[-3000:]}")
            if self.cli.wait_for_service(timeout_sec=0.2):
                return True
        return False

    def call(self, request, timeout=30.0):
        """The response, or None when none arrived within ``timeout`` (a lost response)."""
        fut = self.cli.call_async(request)
        done = threading.Event()
        fut.add_done_callback(lambda _f: done.set())
        end = time.monotonic() + timeout
        while not (done.wait(0.05) or fut.done()):
            if time.monotonic() > end:
                self.cli.remove_pending_request(fut)
                return None
        return fut.result()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.thread.join(5.0)


def client_qos():
    """Service client QoS for many clients in one process: keep every reply until it is taken."""
    from gmd_ros.ros.node import SERVICE_QOS

    return SERVICE_QOS


def rss_mb(pid) -> float:
    import psutil

    return psutil.Process(pid).memory_info().rss / 2 ** 20


# SIGINT -> exit: the node's own shutdown work takes well under a CPU-second, but on two cores shared
# with other jobs its wall time ranges from ~1.5 s to more than 15 s.  A bound on the CPU time the node
# spends after SIGINT holds whatever the machine's load; the wall-clock limit only tells a hang (the
# node never exits) from a slow exit.
SHUTDOWN_HANG_S = 90.0


def _hang_report(ps) -> str:
    """What the node's threads are doing (state and kernel wait channel) when it does not exit."""
    lines = []
    for t in ps.threads():
        try:
            with open(f"/proc/{ps.pid}/task/{t.id}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
            with open(f"/proc/{ps.pid}/task/{t.id}/wchan") as f:
                wchan = f.read().strip()
        except OSError:
            state, wchan = "?", "?"
        lines.append(f"thread {t.id}: state {state}, wchan {wchan}, cpu {t.user_time + t.system_time:.2f} s")
    return "\n".join(lines)


def interrupt(proc, hang_s: float = SHUTDOWN_HANG_S) -> tuple:
    """SIGINT to the node process ``proc``: ``(exit code, wall seconds, CPU seconds the node spent
    after the signal)``; fails the test, with what its threads are doing, when it has not exited
    after ``hang_s``."""
    import psutil

    ps = psutil.Process(proc.pid)
    t = ps.cpu_times()
    cpu0, cpu = t.user + t.system, 0.0
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    while proc.poll() is None and time.monotonic() - t0 < hang_s:
        try:
            t = ps.cpu_times()  # sampled while it runs: after the exit it cannot be read
            cpu = t.user + t.system - cpu0
        except psutil.NoSuchProcess:
            break
        time.sleep(0.05)
    wall = time.monotonic() - t0
    if proc.poll() is None:
        report = _hang_report(ps)
        pytest.fail(f"the node did not exit within {hang_s:.0f} s of SIGINT ({cpu:.2f} s CPU since; "
                    f"load {os.getloadavg()}):\n{report}\n{node_output(proc)[-3000:]}")
    return proc.wait(5), wall, cpu


# ------------------------------------------------------------------------------------ load
def cheap_request(i: int, duration: float = 0.4):
    """A valid, cheap plan request (8 frames, 1 candidate) with a goal that varies with ``i``."""
    return motion_request(goal=(0.4 + 0.05 * (i % 7), 0.1 * ((i % 5) - 2)), duration=duration, seed=i,
                          candidates=1)


def _stats(lat):
    lat = sorted(lat)
    if not lat:
        return {}
    pick = lambda q: lat[min(len(lat) - 1, int(q * len(lat)))]  # noqa: E731
    return {"mean_ms": 1e3 * sum(lat) / len(lat), "p50_ms": 1e3 * pick(0.5), "p95_ms": 1e3 * pick(0.95),
            "max_ms": 1e3 * lat[-1]}


def run_load(ctx, service, sequential=200, clients=8, per_client=3, pid=None, call_timeout=30.0,
             deadline_s=300.0, duration=0.4, settle_s=0.0):
    """``sequential`` requests from one client, then ``clients`` client nodes (each on its own
    executor thread) that each keep calling until ``per_client`` plans succeeded (a BUSY answer
    is counted and retried).  Every call must get a response within ``call_timeout``; a call
    without one is a lost response.  Returns the counts, latencies and the node's RSS (MB)."""
    from gmd_ros.types import Status

    out = {"sequential": sequential, "clients": clients, "per_client": per_client}
    if pid is not None:
        out["rss_before_mb"] = rss_mb(pid)
    seq = Caller(ctx, f"load_seq_{os.getpid()}", service)
    assert seq.wait(30.0), f"{service} not available"
    counts = {"calls": 0, "ok": 0, "busy": 0, "other": 0, "lost": 0}
    other: list = []
    lat: list = []
    t0 = time.perf_counter()
    try:
        for i in range(sequential):
            t = time.perf_counter()
            res = seq.call(cheap_request(i, duration), call_timeout)
            lat.append(time.perf_counter() - t)
            counts["calls"] += 1
            if res is None:
                counts["lost"] += 1
            elif res.success:
                counts["ok"] += 1
            elif res.error_code == Status.BUSY:
                counts["busy"] += 1
            else:
                counts["other"] += 1
                other.append((res.error_code, res.error_msg))
    finally:
        seq.close()
    out["sequential_s"] = time.perf_counter() - t0
    out["sequential_counts"] = dict(counts)
    out["sequential_latency"] = _stats(lat)
    if pid is not None:
        out["rss_after_sequential_mb"] = rss_mb(pid)

    callers = [Caller(ctx, f"load_c{k}_{os.getpid()}", service) for k in range(clients)]
    ccounts = {"calls": 0, "ok": 0, "busy": 0, "other": 0, "lost": 0}
    clat: list = []
    lost_calls: list = []
    lock = threading.Lock()
    barrier = threading.Barrier(clients)
    end = time.monotonic() + deadline_s

    def client(k, c):
        assert c.wait(30.0)
        time.sleep(settle_s)  # discovery of the client's response reader by the server
        barrier.wait(60.0)
        done = n = 0
        i = 1000 * (k + 1)
        while done < per_client and time.monotonic() < end:
            n += 1
            t = time.perf_counter()
            res = c.call(cheap_request(i, duration), call_timeout)
            dt = time.perf_counter() - t
            i += 1
            with lock:
                ccounts["calls"] += 1
                clat.append(dt)
                if res is None:
                    ccounts["lost"] += 1
                    lost_calls.append({"client": k, "call": n, "after_s": round(time.perf_counter() - t0, 2)})
                elif res.success:
                    ccounts["ok"] += 1
                    done += 1
                elif res.error_code == Status.BUSY:
                    ccounts["busy"] += 1
                else:
                    ccounts["other"] += 1
                    other.append((res.error_code, res.error_msg))
            if res is not None and res.error_code == Status.BUSY:
                time.sleep(0.05)  # a client backing off before it retries

    t0 = time.perf_counter()
    threads = [threading.Thread(target=client, args=(k, c), daemon=True) for k, c in enumerate(callers)]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(deadline_s + 60.0)
    finally:
        for c in callers:
            c.close()
    out["concurrent_s"] = time.perf_counter() - t0
    out["concurrent_counts"] = ccounts
    out["concurrent_latency"] = _stats(clat)
    out["other_errors"] = other[:10]
    out["lost_calls"] = lost_calls[:20]
    if pid is not None:
        out["rss_after_mb"] = rss_mb(pid)
        out["rss_growth_mb"] = out["rss_after_mb"] - out["rss_before_mb"]
    return out


def format_load(r) -> str:
    s, c = r["sequential_counts"], r["concurrent_counts"]
    lines = [
        f"sequential: {s['calls']} calls in {r['sequential_s']:.1f} s: {s['ok']} ok, {s['busy']} busy, "
        f"{s['other']} other, {s['lost']} lost; latency " + _fmt_lat(r["sequential_latency"]),
        f"concurrent: {r['clients']} clients x {r['per_client']} plans: {c['calls']} calls in "
        f"{r['concurrent_s']:.1f} s: {c['ok']} ok, {c['busy']} busy, {c['other']} other, {c['lost']} lost; "
        f"latency " + _fmt_lat(r["concurrent_latency"]),
    ]
    if "rss_before_mb" in r:
        lines.append(f"node RSS: {r['rss_before_mb']:.1f} MB before, {r['rss_after_sequential_mb']:.1f} MB after "
                     f"the sequential run, {r['rss_after_mb']:.1f} MB after all "
                     f"(growth {r['rss_growth_mb']:+.1f} MB)")
    return "\n".join(lines)


def _fmt_lat(d):
    return ", ".join(f"{k[:-3]} {v:.0f} ms" for k, v in d.items()) if d else "-"
