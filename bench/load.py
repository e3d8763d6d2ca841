#!/usr/bin/env python3
"""Load benchmark for the gmd_planner node: a bigger run of test/system/test_load.py.

Starts ``python -m gmd_ros.ros.lifecycle`` on tiny random checkpoints (or --trajectory/--motion files),
sends ``--sequential`` requests from one client, then ``--clients`` concurrent client nodes that
each need ``--per-client`` successful plans (BUSY answers counted and retried), and prints the
counts (ok / busy / other / lost), latencies, the node's RSS before and after, and the lost calls.
The clients create their service clients with the node's SERVICE_QOS (keep all): with the
default depth of 10, replies were lost without an error under 16 clients.

    . ./env.sh && python bench/load.py --sequential 1000 --clients 16 --per-client 10
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import random
import signal
import sys
import tempfile
import time

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(TOP, "test"))
sys.path.insert(0, TOP)


print = functools.partial(print, flush=True)  # noqa: A001 -- progress visible when piped


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sequential", type=int, default=1000)
    ap.add_argument("--clients", type=int, default=16)
    ap.add_argument("--per-client", type=int, default=10)
    ap.add_argument("--duration", type=float, default=0.4, help="seconds of motion per request (0.4 = 8 frames)")
    ap.add_argument("--max-queue", type=int, default=2)
    ap.add_argument("--trajectory", default="", help="checkpoint (default: a tiny random model)")
    ap.add_argument("--motion", default="")
    ap.add_argument("--call-timeout", type=float, default=60.0, help="seconds without a reply = a lost reply")
    ap.add_argument("--settle", type=float, default=0.0,
                    help="seconds each client waits after wait_for_service before its first call")
    ap.add_argument("--json", default="", help="also write the numbers here")
    args = ap.parse_args()

    os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(101, 200)))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy

    from harness import format_load, run_load, start_node_process, write_tiny_models

    tmp = tempfile.mkdtemp(prefix="gmd_load_")
    traj, motion = (args.trajectory, args.motion) if args.trajectory and args.motion else write_tiny_models(tmp)
    ns = f"/bench_load{os.getpid()}"
    t0 = time.perf_counter()
    proc = start_node_process(traj, motion, namespace=ns, max_queue=args.max_queue, plan_timeout=60.0)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        from harness import Caller, cheap_request

        warm = Caller(ctx, "bench_warm", f"{ns}/generate_motion")
        if not warm.wait(120.0, proc):
            raise SystemExit("the node never served generate_motion")
        print(f"node up in {time.perf_counter() - t0:.1f} s (pid {proc.pid})")
        for i in range(3):
            warm.call(cheap_request(i, args.duration), 60.0)
        warm.close()
        r = run_load(ctx, f"{ns}/generate_motion", args.sequential, args.clients, args.per_client, pid=proc.pid,
                     call_timeout=args.call_timeout, deadline_s=1800.0, duration=args.duration, settle_s=args.settle)
        print(format_load(r))
        s, c = r["sequential_counts"], r["concurrent_counts"]
        lost = s["lost"] + c["lost"]
        t = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(60)
        r["sigint_exit_code"], r["sigint_exit_s"] = rc, time.perf_counter() - t
        print(f"SIGINT: exit code {rc} after {r['sigint_exit_s']:.1f} s")
        print(f"inputs tried {s['calls'] + c['calls']}, answered {s['calls'] + c['calls'] - lost}, "
              f"lost {lost}, crashes {0 if rc == 0 else 1}")
        if args.json:
            with open(args.json, "w") as f:
                json.dump(r, f, indent=1)
        return 0 if lost == 0 and s["other"] == 0 and c["other"] == 0 and rc == 0 else 1
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        ctx.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
