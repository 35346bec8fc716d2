# One body of a mocap frame: its name (the rigid body's, e.g. dog_0) and its pose in the frame's
# frame_id (metres; yaw in the quaternion). The layout of motion_capture_tracking_interfaces/NamedPose.
string name
geometry_msgs/Pose pose
