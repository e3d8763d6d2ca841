"""The planning worker (gmd_ros.ros.worker): a cancel reaches the job whether it comes before or
after the job is queued."""
import pytest

pytestmark = pytest.mark.ros


def test_a_cancel_reaches_the_job_whether_it_comes_before_or_after_the_job_is_queued():
    from gmd_ros.ros.worker import Job, JobSlot

    early, job = JobSlot(), Job(lambda _j: None)
    early.cancel()
    early.append(job)
    assert job.cancel_requested.is_set() and early.canceled
    late, job = JobSlot(), Job(lambda _j: None)
    late.append(job)
    assert not job.cancel_requested.is_set()
    late.cancel()
    assert job.cancel_requested.is_set()
