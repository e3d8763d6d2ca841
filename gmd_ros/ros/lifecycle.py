"""The planner node's process: start-up (a failure is a [FATAL] line and exit code 1), spinning
until SIGINT/SIGTERM, a shutdown that answers every running request, and a quick exit."""
from __future__ import annotations

import gc
import os
import signal
import threading
import time

# oneDNN keeps a compiled primitive per layer and tensor shape; plans come in many lengths, and
# its default of 1024 lets the node's memory grow with each new one (set before torch loads)
os.environ.setdefault("ONEDNN_PRIMITIVE_CACHE_CAPACITY", "64")

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from gmd_ros.ros.executor import PoolExecutor
from gmd_ros.ros.node import GmdPlannerNode


def spin_until_signal(node: GmdPlannerNode, executor) -> None:
    """Spin until SIGINT/SIGTERM, then answer the running requests before the context goes."""
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_a: stop.set())
    while not stop.is_set() and rclpy.ok(context=executor.context):
        executor.spin_once(timeout_sec=0.1)
    node.get_logger().info("shutting down")
    node.begin_shutdown()
    end = time.monotonic() + 3.0  # the cancelled plan's response or action result goes out
    while time.monotonic() < end and node.active_requests():
        executor.spin_once(timeout_sec=0.05)
    end = min(end, time.monotonic() + 0.3)  # an action result waits for the client's get_result
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)


def main(args=None) -> int:
    # The node handles SIGINT itself: rclpy's handler would shut the context down at once, and a
    # running action could then neither publish nor report its result.
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)  # parses --params-file
        node = GmdPlannerNode()
    except Exception as exc:  # a bad params file, checkpoint or parameter: a [FATAL] line, exit code 1
        rclpy.logging.get_logger("gmd_planner").fatal(f"failed to start: {exc}")
        rclpy.try_shutdown()
        return 1
    gc.freeze()  # what start-up built (models, modules) is never scanned again: no long collector pauses
    executor = PoolExecutor(num_threads=int(node.p("max_queue")) + 4)
    executor.add_node(node)
    try:
        spin_until_signal(node, executor)
    except ExternalShutdownException:
        pass
    finally:
        node.begin_shutdown()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def exit_process(code: int) -> None:
    """End the process with ``code`` once the exit handlers have run (rclpy's logging among them),
    without the interpreter's teardown: freeing the models' memory object by object takes seconds on
    a busy machine, which launch would answer with SIGTERM."""
    import atexit
    import os
    import sys

    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    exit_process(main())
