"""siamsa_ros: the ROS 2 Jazzy adapter around siamsa_core.

``node`` (the tracking node), ``params`` (its parameter table), ``conversions`` (messages to
numpy and back), ``geometry`` (box to 3-D position), ``bag`` (rosbag2 tools), ``cli`` (the
``siamsa`` subcommands of this package).
"""
