"""Message conversions (gmd_ros.ros.convert): the Nav2 error codes follow the statuses."""
import pytest
from harness import Nav2ResultWithMessage

pytestmark = pytest.mark.ros


def test_nav2_error_codes_follow_the_statuses():
    from gmd_ros.ros.convert import NAV2_ERRORS, fill_nav2_result
    from gmd_ros.types import MotionResult, Status

    assert set(NAV2_ERRORS) == set(Status)
    for status, name in ((Status.START_OCCUPIED, "START_OCCUPIED"), (Status.GOAL_OUTSIDE_MAP, "GOAL_OUTSIDE_MAP"),
                         (Status.NO_VALID_PLAN, "NO_VALID_PATH"), (Status.TIMEOUT, "TIMEOUT")):
        res = Nav2ResultWithMessage()
        fill_nav2_result(res, MotionResult(status, "why"), None)
        assert res.error_code == getattr(Nav2ResultWithMessage, name) and res.error_msg == "why"
