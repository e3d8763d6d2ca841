"""The generated interfaces work end to end with real rclpy."""
import pytest

pytestmark = pytest.mark.ros


def test_service_round_trip_with_generated_types(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from gmd_ros.msg import Keyframe
    from gmd_ros.srv import GenerateMotion
    from gmd_ros.types import Status

    node = rclpy.create_node("interfaces_test", context=ros_context)
    seen = {}

    def handle(request, response):
        seen["text"] = request.text
        seen["keyframes"] = [(k.time_from_start, k.x, k.y) for k in request.keyframes]
        response.success = False
        response.error_code = GenerateMotion.Response.GOAL_OCCUPIED
        response.error_msg = "goal inside an obstacle"
        response.plan.text = request.text
        response.plan.fps = 20.0
        return response

    node.create_service(GenerateMotion, "generate_motion", handle)
    client = node.create_client(GenerateMotion, "generate_motion")
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        assert client.wait_for_service(timeout_sec=5.0)
        req = GenerateMotion.Request(text="a person walks forward", duration=6.0)
        req.keyframes = [Keyframe(time_from_start=2.0, x=1.0, y=-0.5)]
        future = client.call_async(req)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        res = future.result()
    finally:
        executor.shutdown()
        node.destroy_node()
    assert res is not None, "no response"
    assert seen == {"text": "a person walks forward", "keyframes": [(2.0, 1.0, -0.5)]}
    assert (res.success, res.error_msg, res.plan.text, res.plan.fps) == (
        False, "goal inside an obstacle", "a person walks forward", 20.0)
    # The srv's constants are the Python enum's numbers.
    assert res.error_code == Status.GOAL_OCCUPIED == 7


def test_error_codes_match_python_enum():
    from gmd_ros.action import GenerateMotion as GenerateMotionAction
    from gmd_ros.srv import GenerateMotion
    from gmd_ros.types import Status

    for status in Status:
        name = "NONE" if status is Status.OK else status.name
        assert getattr(GenerateMotion.Response, name) == int(status)
        assert getattr(GenerateMotionAction.Result, name) == int(status)
