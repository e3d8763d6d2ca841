#!/usr/bin/env python3
"""Main job (`make demo`). STAND-IN until the planner node lands: checks the built interfaces."""
import sys

print("gmd_ros demo STAND-IN: the planner is not built yet; checking the ROS interfaces only.")
from gmd_ros.srv import GenerateMotion  # noqa: E402

print("GenerateMotion request fields:", list(GenerateMotion.Request.get_fields_and_field_types()))
sys.exit(0)
