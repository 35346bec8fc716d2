# One whole mocap frame: every body the mocap saw at header.stamp, in one message (the layout of
# motion_capture_tracking_interfaces/NamedPoseArray, which crazyswarm2 reads). A body the mocap
# lost in this frame (an occluded marker) is absent, not repeated from an earlier frame.
# The simulator publishes it beside the per-body PoseStamped topics; a node given the parameter
# frame_topic reads it in place of those (one message per frame instead of one per body).
std_msgs/Header header
NamedPose[] poses
