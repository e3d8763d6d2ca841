"""gmd_ros: Guided Motion Diffusion (GMD) motion planning for ROS 2.

The functional core (``gmd_ros.motion``, ``gmd_ros.diffusion``, ``gmd_ros.models``,
``gmd_ros.goals``, ``gmd_ros.maps``, ``gmd_ros.planner``) imports no ROS module.
The ROS shell lives in ``gmd_ros.ros``.

rosidl generates a Python package with this same name (``gmd_ros.msg``, ``gmd_ros.srv``,
``gmd_ros.action``); the hand-written modules are installed into it.  Extending ``__path__``
lets a checkout on ``sys.path`` (tests) still find the generated interfaces of the built package.
"""
from pkgutil import extend_path

__path__ = extend_path(__path__, __name__)

__version__ = "0.1.0"
