"""siamsa_ros: the ROS 2 Jazzy adapter around siamsa_core (the node lands with its own issue)."""
