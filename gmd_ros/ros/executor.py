"""The node's executor: rclpy's MultiThreadedExecutor without its resubmission storm.

rclpy's executor yields a callback's task again, before it waits for new work, as long as the task
has neither started nor finished.  In a MultiThreadedExecutor a task handed to the thread pool
has not started until a pool thread picks it up, so the spinning thread hands the same task to the
pool again and again, without waiting, holding the GIL the pool threads need to start it
(rclpy issue #1452, fixed in rclpy 10.0.4; the Kilted wheels carry 9.1.2).  With the planner's
torch threads on both cores this lasted 0.1-0.35 s after a goal_pose arrived, and the playback
timer, which needs the same pool, missed frames.

Here a task is handed to the pool once; when it is yielded again before it has started, the
spinning thread waits (with the GIL released) for it to start instead of spinning.
"""
from __future__ import annotations

import threading
from typing import Dict, Optional

from rclpy.executors import (ConditionReachedException, ExternalShutdownException, MultiThreadedExecutor,
                             ShutdownException, TimeoutException)

START_WAIT = 0.01  # s the spinning thread waits for a queued task to start before it looks again


class PoolExecutor(MultiThreadedExecutor):
    """A MultiThreadedExecutor that hands each task to its thread pool once until it starts."""

    def __init__(self, num_threads: Optional[int] = None, *, context=None):
        super().__init__(num_threads, context=context)
        self._queued: Dict[object, threading.Event] = {}  # task -> set when a pool thread starts it
        self._queued_lock = threading.Lock()

    def queued_tasks(self) -> int:
        """Tasks handed to the pool that no pool thread has started yet."""
        with self._queued_lock:
            return len(self._queued)

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False) -> None:
        try:
            handler, _entity, _node = self.wait_for_ready_callbacks(timeout_sec, None, wait_condition)
        except (ExternalShutdownException, ShutdownException, TimeoutException, ConditionReachedException):
            return
        with self._queued_lock:
            started = self._queued.get(handler)
            fresh = started is None
            if fresh:
                started = self._queued[handler] = threading.Event()
        if not fresh:  # still waiting in the pool: let a pool thread take it
            started.wait(START_WAIT)
            return
        self._executor.submit(self._start, handler, started)
        self._futures.append(handler)
        for future in self._futures[:]:  # as rclpy's: a finished callback's exception is raised here
            if future.done():
                self._futures.remove(future)
                future.result()

    def _start(self, handler, started: threading.Event) -> None:
        with self._queued_lock:
            self._queued.pop(handler, None)
        started.set()
        handler()
