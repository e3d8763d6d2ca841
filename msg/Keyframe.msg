# A ground location the pelvis must reach at a given time after the start of the motion.
# Coordinates are in the frame of the request's goal/start header (the map frame), metres.

float64 time_from_start   # seconds after the start of the motion (0 < t <= duration)
float64 x
float64 y
bool has_yaw              # when true, the person should face `yaw` (radians about z) at that time
float64 yaw
