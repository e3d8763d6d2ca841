"""Load: the node as a real process on tiny checkpoints, called over loopback DDS.

50 sequential requests, then 16 concurrent client nodes (in this one process) that each need 3
successful plans (BUSY answers are counted and retried): every call must get a response (zero lost), sequential
calls are never BUSY, and the node's RSS before and after is reported (and bounded).  Sized for
CI (well under a minute on two busy cores); bench/load.py runs the same thing bigger.
"""
from __future__ import annotations

import os
import signal
import time

import pytest

from harness import format_load, interrupt, node_output, rss_mb, run_load, start_node_process, write_tiny_models

pytestmark = pytest.mark.ros

SEQUENTIAL, CLIENTS, PER_CLIENT = 50, 16, 3
LEAK_MB_PER_REQUEST = 0.1


@pytest.fixture(scope="module")
def node_process(tmp_path_factory):
    traj, motion = write_tiny_models(str(tmp_path_factory.mktemp("models")))
    ns = f"/load{os.getpid()}"
    proc = start_node_process(traj, motion, namespace=ns, max_queue=2, plan_timeout=30.0)
    yield proc, ns
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except Exception:  # noqa: BLE001
            proc.kill()
            proc.wait()


@pytest.fixture(scope="module")
def ctx():
    import rclpy

    c = rclpy.Context()
    rclpy.init(context=c)
    yield c
    c.try_shutdown()


def test_load_no_lost_responses(node_process, ctx):
    from harness import Caller

    proc, ns = node_process
    warm = Caller(ctx, f"load_warm_{os.getpid()}", f"{ns}/generate_motion")
    try:
        assert warm.wait(90.0, proc), "the node process never served generate_motion"
        from harness import cheap_request

        for i in range(3):  # first plans (allocator, caches) before the RSS baseline
            res = warm.call(cheap_request(i), 60.0)
            assert res is not None and res.success, res and res.error_msg
    finally:
        warm.close()

    r = run_load(ctx, f"{ns}/generate_motion", SEQUENTIAL, CLIENTS, PER_CLIENT, pid=proc.pid,
                 call_timeout=30.0, deadline_s=120.0)
    print("\n" + format_load(r))
    s, c = r["sequential_counts"], r["concurrent_counts"]
    assert s == {"calls": SEQUENTIAL, "ok": SEQUENTIAL, "busy": 0, "other": 0, "lost": 0}, (s, r["other_errors"])
    assert c["lost"] == 0 and c["other"] == 0, (c, r["other_errors"], r["lost_calls"])
    assert c["ok"] == CLIENTS * PER_CLIENT  # every client got all its plans
    assert c["calls"] == c["ok"] + c["busy"]  # every call answered: a plan or BUSY
    assert proc.poll() is None, "the node process died"
    # a leak of 0.1 MB per request (about 10 MB over these ~100 plans) fails this
    requests = SEQUENTIAL + c["ok"]
    assert r["rss_growth_mb"] < LEAK_MB_PER_REQUEST * requests, r


SHUTDOWN_CPU_S = 10.0  # the node's own work after SIGINT (harness.interrupt), whatever the machine's load


def test_sigint_after_load_exits_cleanly(node_process):
    proc, _ = node_process
    assert proc.poll() is None
    rss = rss_mb(proc.pid)
    rc, wall, cpu = interrupt(proc)
    err = node_output(proc)
    print(f"\nnode RSS at SIGINT {rss:.1f} MB; exit code {rc} after {wall:.2f} s wall, {cpu:.2f} s CPU "
          f"(load {os.getloadavg()[0]:.1f})")
    assert rc == 0, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    assert cpu < SHUTDOWN_CPU_S, f"shutdown took {cpu:.2f} s of CPU ({wall:.2f} s wall)"
