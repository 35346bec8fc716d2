# Wheel speeds of a differential-drive robot (Khepera IV), from the unicycle bridge.
# header.stamp is the mocap frame the command answers; frame_id is the robot's body frame.
std_msgs/Header header

# Rim speeds of the wheels, m/s (positive drives the robot forward).
float64 left
float64 right

# The same speeds in Khepera IV speed units (1 unit = 0.6781 mm/s), rounded to the nearest unit.
int32 left_units
int32 right_units

# True when the command was scaled down to the wheel speed limit (the curvature is kept).
bool saturated
