"""The node's executor (gmd_ros.ros.executor): a task waiting for a pool thread is handed to the
pool once, not once per spin; it still runs; a callback's exception still comes out of spin_once."""
import threading

import pytest

pytestmark = [pytest.mark.ros,
              pytest.mark.filterwarnings("ignore:MultiThreadedExecutor is used with a single thread")]


def _submissions(executor) -> list:
    """Record the rclpy Task of every hand-over to ``executor``'s thread pool."""
    from rclpy.task import Task

    pool, seen = executor._executor, []
    submit = pool.submit

    def recording(fn, *args, **kwargs):
        seen.extend(a for a in (fn, *args) if isinstance(a, Task))
        return submit(fn, *args, **kwargs)

    pool.submit = recording
    return seen


def _busy_pool_then_a_timer(ctx, executor_cls):
    """One pool thread held by a blocking callback, and a second timer that becomes ready behind
    it; the test thread spins 20 times.  ``(submissions, ran, release)``."""
    import rclpy
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

    node = rclpy.create_node("executor_test", context=ctx)
    executor = executor_cls(num_threads=1, context=ctx)
    executor.add_node(node)
    release, blocking, ran = threading.Event(), threading.Event(), threading.Event()

    def block():
        if not blocking.is_set():
            blocking.set()
            release.wait(10.0)

    node.create_timer(0.001, block, callback_group=MutuallyExclusiveCallbackGroup())
    while not blocking.is_set():
        executor.spin_once(timeout_sec=0.1)
    seen = _submissions(executor)
    second = node.create_timer(0.001, ran.set, callback_group=MutuallyExclusiveCallbackGroup())
    for _ in range(20):
        executor.spin_once(timeout_sec=0.05)
    return executor, node, second, seen, ran, release


def test_a_task_waiting_for_a_pool_thread_is_handed_over_once_and_then_runs(ros_context):
    from gmd_ros.ros.executor import PoolExecutor

    executor, node, second, seen, ran, release = _busy_pool_then_a_timer(ros_context, PoolExecutor)
    try:
        assert seen, "the second timer's task was never handed to the pool"
        assert len(seen) == len(set(map(id, seen))), f"{len(seen)} hand-overs of {len(set(map(id, seen)))} tasks"
        assert executor.queued_tasks() >= 1 and not ran.is_set()
        release.set()
        for _ in range(100):
            if ran.is_set():
                break
            executor.spin_once(timeout_sec=0.05)
        assert ran.is_set(), "the queued task never ran"
    finally:
        release.set()
        executor.shutdown()
        node.destroy_node()


def test_rclpys_multithreaded_executor_hands_the_same_waiting_task_over_again(ros_context):
    """What PoolExecutor is for: if this fails, rclpy no longer resubmits (its issue #1452 fixed in
    the installed version) and PoolExecutor can go."""
    from rclpy.executors import MultiThreadedExecutor

    executor, node, second, seen, ran, release = _busy_pool_then_a_timer(ros_context, MultiThreadedExecutor)
    try:
        assert len(seen) > len(set(map(id, seen)))
    finally:
        release.set()
        executor.shutdown()
        node.destroy_node()


def test_an_exception_in_a_callback_comes_out_of_spin_once(ros_context):
    import rclpy

    from gmd_ros.ros.executor import PoolExecutor

    node = rclpy.create_node("executor_error_test", context=ros_context)
    executor = PoolExecutor(num_threads=2, context=ros_context)
    executor.add_node(node)

    def fail():
        raise ValueError("from the callback")

    node.create_timer(0.001, fail)
    try:
        with pytest.raises(ValueError, match="from the callback"):
            for _ in range(200):
                executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
