"""Faults: bad checkpoints, a map replaced mid-plan, a client that vanishes mid-call,
SIGINT during a plan, and the limits exposed as parameters."""
from __future__ import annotations

import contextlib
import hashlib
import os
import signal
import struct
import threading
import time

import numpy as np
import pytest

from harness import (Caller, NodeHarness, action_goal, action_server_ready, grid_msg, interrupt,
                     motion_request, node_output, room_map, start_node_process, tiny_planner,
                     write_tiny_models)

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("ckpt")
    traj, motion = write_tiny_models(str(d))
    return d, traj, motion


def _damage(src, dst, kind, other=None):
    raw = open(src, "rb").read()
    if kind == "missing":
        return str(dst) + ".absent"
    if kind == "empty":
        data = b""
    elif kind == "truncated":
        data = raw[: len(raw) // 2]
    elif kind == "corrupt_header":
        b = bytearray(raw)
        for i in range(8, 60):
            b[i] = 0x00
        data = bytes(b)
    elif kind == "garbage":
        data = bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8))
    elif kind == "nan_weights":  # a readable file whose tensor bytes were overwritten
        b = bytearray(raw)
        hlen = struct.unpack("<Q", raw[:8])[0]
        for i in range(8 + hlen, len(b), 5):
            b[i] = 0xFF
        data = bytes(b)
    elif kind == "swapped":  # a valid checkpoint of the other model kind
        data = open(other, "rb").read()
    else:
        raise ValueError(kind)
    with open(dst, "wb") as f:
        f.write(data)
    return str(dst)


KINDS = ["missing", "empty", "truncated", "corrupt_header", "garbage", "nan_weights", "swapped"]
EXPECTED = {"missing": "not found", "empty": "empty or truncated", "truncated": "truncated or corrupt",
            "corrupt_header": "truncated or corrupt", "garbage": "truncated or corrupt",
            "nan_weights": "NaN/inf", "swapped": "files swapped"}


@pytest.mark.parametrize("which", ["trajectory_model", "motion_model"])
@pytest.mark.parametrize("kind", KINDS)
def test_bad_checkpoint_fails_node_construction_naming_the_file(ros_context, models, tmp_path, which, kind):
    from rclpy.parameter import Parameter

    from gmd_ros.ros.node import GmdPlannerNode
    from gmd_ros.types import PlanningError, Status

    _d, traj, motion = models
    good = {"trajectory_model": traj, "motion_model": motion}
    other = motion if which == "trajectory_model" else traj
    bad = _damage(good[which], tmp_path / f"bad_{which}.safetensors", kind, other)
    params = dict(good, **{which: bad})
    with pytest.raises(PlanningError) as err:
        GmdPlannerNode(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    assert err.value.status == Status.MODEL_ERROR
    assert bad in err.value.message and EXPECTED[kind] in err.value.message, err.value.message


def test_good_checkpoints_load_with_the_limit_parameters(ros_context, models, tmp_path):
    """The planner limits (a planner.* parameter, the planner_config file) reach the planner built
    from files and are enforced with their code."""
    from rclpy.parameter import Parameter

    from gmd_ros.ros.node import GmdPlannerNode
    from gmd_ros.types import MotionRequest, Pose2D, Status

    _d, traj, motion = models
    config = tmp_path / "planner.yaml"
    config.write_text("planner:\n  limits:\n    max_duration: 2.0\n")
    params = {"trajectory_model": traj, "motion_model": motion, "planner.limits.max_candidates": 3,
              "planner_config": str(config), "planner.stage1.steps": 2, "planner.stage2.steps": 1}
    node = GmdPlannerNode(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    try:
        s = node._planner.settings
        assert (s.limits.max_candidates, s.limits.max_duration) == (3, 2.0)
        base = dict(text="walk", start=Pose2D(), goal=Pose2D(0.5, 0.1, 0.0), seed=1)
        r = node._planner.plan(MotionRequest(duration=1.0, num_candidates=4, **base))
        assert r.status == Status.INVALID_REQUEST and "num_candidates must be in 1..3" in r.message
        r = node._planner.plan(MotionRequest(duration=2.5, num_candidates=1, **base))
        assert r.status == Status.INVALID_REQUEST and "exceeds the limit 2.0 s" in r.message
        r = node._planner.plan(MotionRequest(duration=1.0, num_candidates=1, **base))
        assert r.status == Status.OK, r.message
        assert node.p("max_map_cells") == 16_000_000  # the default of the node-side limit
    finally:
        node.destroy_node()


@pytest.mark.parametrize("kind", ["missing", "truncated"])
def test_main_logs_a_start_up_error_naming_the_file(models, tmp_path, capfd, kind):
    from gmd_ros.ros.lifecycle import main

    _d, traj, motion = models
    bad = _damage(motion, tmp_path / "motion_bad.safetensors", kind)
    rc = main(["gmd_planner", "--ros-args", "-p", f"trajectory_model:={traj}", "-p", f"motion_model:={bad}",
               "-p", "require_map:=false"])
    err = capfd.readouterr().err  # the ROS logger (and /rosout), not print()
    assert rc == 1
    assert "[FATAL]" in err and "[gmd_planner]: failed to start:" in err and bad in err, err
    assert "Traceback" not in err


# ---------------------------------------------------------------------------------- map swapped mid-plan
class _SdfProbe:
    """Delegates to one SDF and counts the queries made after ``swapped`` is set."""

    def __init__(self, sdf, swapped):
        self._sdf, self._swapped, self.after = sdf, swapped, 0

    def __call__(self, xy):
        self.after += self._swapped.is_set()
        return self._sdf(xy)

    def query(self, xy):
        return self(xy)

    def contains(self, xy):
        return self._sdf.contains(xy)

    def __getattr__(self, name):
        return getattr(self._sdf, name)


class SwapDuringPlan:
    """Planner wrapper: records the SDF it got, and at the first progress step has the map replaced."""

    def __init__(self, inner, swap):
        self.inner, self.swap = inner, swap
        self.got, self.probe, self.current_after_swap = [], None, []
        self.swapped = threading.Event()

    def plan(self, request, sdf=None, progress=None, should_cancel=None):
        self.got.append(sdf)
        self.probe = probe = _SdfProbe(sdf, self.swapped)

        def prog(fraction, *a):
            if not self.swapped.is_set():
                self.current_after_swap.append(self.swap())  # returns the node's SDF after the swap
                self.swapped.set()
            if progress is not None:
                progress(fraction, *a)

        return self.inner.plan(request, sdf=probe, progress=prog, should_cancel=should_cancel)


def test_map_replaced_during_a_plan_leaves_the_plan_on_one_map(ros_context):
    from gmd_ros.types import Status

    holder = {}

    def swap():
        h = holder["h"]
        blocked = room_map()
        blocked[38:46, 44:56] = 100  # a wall over the goal (0.8, 0.2) and around it
        before = h.node._sdf
        h.publish_map(grid_msg(blocked))  # the map callback runs on another executor thread
        assert h.node._sdf is not before
        return h.node._sdf

    wrapper = SwapDuringPlan(tiny_planner(), swap)
    h = NodeHarness(ros_context, wrapper, {"require_map": True, "playback": False, "publish_sdf": False})
    holder["h"] = h
    try:
        h.publish_map(grid_msg(room_map()))
        old = h.node._sdf
        digest = hashlib.sha256(old.values.tobytes()).hexdigest()
        res = h.call(motion_request(goal=(0.8, 0.2), duration=1.0, candidates=2))
        assert wrapper.got == [old]                      # the plan got the map current at its start
        new = wrapper.current_after_swap[0]
        assert new is not old and h.node._sdf is new     # the map really changed mid-plan
        assert wrapper.probe.after > 0                   # and the plan kept querying after that ...
        assert hashlib.sha256(old.values.tobytes()).hexdigest() == digest  # ... an unchanged old map
        assert res.success, res.error_msg                # consistent with the old map: the goal is free
        # the next plan is on the new map, where the goal is inside the wall
        res = h.call(motion_request(goal=(0.8, 0.2), duration=1.0))
        assert (res.success, res.error_code) == (False, Status.GOAL_OCCUPIED), res.error_msg
        assert h.node.escaped == [] and h.alive()
    finally:
        h.close()


# ---------------------------------------------------------------------------------- vanishing clients
class Gate:
    """Planner wrapper that holds each plan until released."""

    def __init__(self, inner):
        self.inner = inner
        self.started, self.release, self.finished = threading.Event(), threading.Event(), threading.Event()

    def plan(self, request, sdf=None, progress=None, should_cancel=None):
        self.started.set()
        assert self.release.wait(30.0)
        try:
            return self.inner.plan(request, sdf=sdf, progress=progress, should_cancel=should_cancel)
        finally:
            self.finished.set()

    def reset(self):
        self.started.clear(), self.release.clear(), self.finished.clear()


def test_client_that_disappears_mid_call_leaves_the_node_unaffected(ros_context):
    from rclpy.action import ActionClient

    from gmd_ros.action import GenerateMotion as GenerateMotionAction

    gate = Gate(tiny_planner())
    h = NodeHarness(ros_context, gate, {"require_map": False, "playback": False, "publish_sdf": False})
    try:
        ns = h.namespace
        for round_ in range(2):
            # service client
            gate.reset()
            c = Caller(ros_context, f"vanishing_srv_{round_}", f"{ns}/generate_motion")
            assert c.wait(10.0)
            c.cli.call_async(motion_request(seed=round_))
            assert gate.started.wait(10.0)
            c.close()                       # the client node is gone while its call is planned
            gate.release.set()
            assert gate.finished.wait(30.0)
            # action client
            gate.reset()
            c = Caller(ros_context, f"vanishing_act_{round_}", f"{ns}/generate_motion")
            ac = ActionClient(c.node, GenerateMotionAction, f"{ns}/plan_motion")
            assert action_server_ready(ac, 10.0)
            goal = GenerateMotionAction.Goal()
            req = motion_request(seed=10 + round_)
            for name in GenerateMotionAction.Goal.get_fields_and_field_types():
                setattr(goal, name, getattr(req, name))
            ac.send_goal_async(goal, feedback_callback=lambda _m: None)
            assert gate.started.wait(10.0)
            ac.destroy()
            c.close()
            gate.release.set()
            assert gate.finished.wait(30.0)
        time.sleep(0.3)  # the responses to the vanished clients are sent
        gate.release.set()  # from here on plans pass straight through
        for seed in range(3):
            res = h.call(motion_request(seed=20 + seed))
            assert res.success, res.error_msg
        assert h.node.escaped == [] and h.alive(), (h.node.escaped, h.spin_error)
        assert h.node._worker._slots._value == h.node.p("max_queue") + 1  # every slot is free again
    finally:
        gate.release.set()
        h.close()


# ---------------------------------------------------------------------------------- SIGINT mid-plan
@contextlib.contextmanager
def long_plan_node(models, ctx, tag):
    """The node as a process whose plans take hundreds of steps, and a Caller: (proc, ns, caller)."""
    _d, traj, motion = models
    ns = f"/{tag}{os.getpid()}"
    proc = start_node_process(traj, motion, namespace=ns, settings={"stage1.step_caps": False},
                              **{"planner.stage1.steps": 500, "planner.stage2.steps": 500})
    c = Caller(ctx, f"{tag}_client", f"{ns}/generate_motion")
    try:
        assert c.wait(90.0, proc), "the node never came up"
        yield proc, ns, c
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        c.close()


def test_sigint_during_a_long_plan_shuts_down_promptly(models, ros_context):
    from gmd_ros.types import Status

    with long_plan_node(models, ros_context, "sigint") as (proc, _ns, c):
        fut = c.cli.call_async(motion_request(duration=6.0, candidates=4))
        time.sleep(2.0)  # the long plan is running (hundreds of steps at ~0.1 s)
        assert proc.poll() is None and not fut.done()
        t0 = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(20)
        took = time.perf_counter() - t0
        err = node_output(proc)
        print(f"\nSIGINT mid-plan: exit code {rc} after {took:.2f} s; "
              f"call answered: {fut.done() and (fut.result().error_code, fut.result().error_msg)}")
        assert rc == 0, err[-3000:]
        assert took < 10.0, took  # not the plan's duration (or plan_timeout)
        assert "Traceback" not in err, err[-3000:]
        assert fut.done(), "the running request got no answer before the node exited"
        assert fut.result().error_code == Status.CANCELED, fut.result().error_msg  # cancelled, not left to finish
        assert "shutting down" in fut.result().error_msg


def test_sigint_during_an_action_ends_it_with_a_shutdown_message(models, ros_context):
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from gmd_ros.action import GenerateMotion as GenerateMotionAction
    from gmd_ros.types import Status

    with long_plan_node(models, ros_context, "sigact") as (proc, ns, c):
        client = ActionClient(c.node, GenerateMotionAction, f"{ns}/plan_motion")
        assert action_server_ready(client, 10.0)
        goal = action_goal(motion_request(duration=6.0, candidates=4))
        seen = threading.Event()
        sent = client.send_goal_async(goal, feedback_callback=lambda _m: seen.set())
        assert NodeHarness.wait_for(sent.done, 10.0) and sent.result().accepted
        result = sent.result().get_result_async()
        assert NodeHarness.wait_for(seen.is_set, 30.0), "no feedback from the running goal"
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(20)
        err = node_output(proc)
        assert rc == 0, err[-3000:]
        assert "Traceback" not in err and "invalid" not in err, err[-3000:]
        assert NodeHarness.wait_for(result.done, 5.0), "the goal got no result before the node exited"
        res = result.result()
        print(f"\nSIGINT during an action: status {res.status}, {res.result.error_code}: {res.result.error_msg}")
        assert res.status in (GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED)
        assert res.result.error_code == Status.CANCELED and "shutting down" in res.result.error_msg


def test_sigint_during_a_default_plan_cancels_it_and_exits_0(ros_context):
    """The embedded models at the default settings: SIGINT while a plan_motion goal runs (its
    feedback seen) cancels the plan between denoising steps; the node logs the cancelled request
    and exits with code 0 within 2 s of its own CPU time (the wall time is printed: on a busy
    machine it stretches with the load)."""
    from rclpy.action import ActionClient

    from gmd_ros.action import GenerateMotion as GenerateMotionAction
    from gmd_ros.models.loading import ModelSettings
    from gmd_ros.types import Status

    if not os.path.isfile(os.path.join(ModelSettings().dir, "motion.safetensors")):
        pytest.skip(f"no embedded default models in {ModelSettings().dir}")
    ns = f"/sigdefault{os.getpid()}"
    proc = start_node_process(None, None, namespace=ns)
    c = Caller(ros_context, "sigdefault_client", f"{ns}/generate_motion")
    try:
        assert c.wait(180.0, proc), "the node never came up"
        client = ActionClient(c.node, GenerateMotionAction, f"{ns}/plan_motion")
        assert action_server_ready(client, 10.0)
        seen = threading.Event()
        goal = action_goal(motion_request(duration=6.0, candidates=4))
        sent = client.send_goal_async(goal, feedback_callback=lambda _m: seen.set())
        assert NodeHarness.wait_for(sent.done, 10.0) and sent.result().accepted
        result = sent.result().get_result_async()
        assert NodeHarness.wait_for(seen.is_set, 60.0), "no feedback from the running goal"
        rc, took, cpu = interrupt(proc, 30.0)
        out = node_output(proc)
        print(f"\nSIGINT during a default plan: exit code {rc} after {took:.2f} s wall, {cpu:.2f} s CPU "
              f"(load {os.getloadavg()[0]:.1f})")
        assert rc == 0, out[-3000:]
        assert cpu < 2.0, f"{cpu:.2f} s of CPU from SIGINT to the exit ({took:.2f} s wall)"  # whatever the load
        assert "request failed: CANCELED" in out and "shutting down" in out, out[-3000:]
        assert "Traceback" not in out, out[-3000:]
        assert NodeHarness.wait_for(result.done, 5.0), "the goal got no result before the node exited"
        assert result.result().result.error_code == Status.CANCELED
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        c.close()
