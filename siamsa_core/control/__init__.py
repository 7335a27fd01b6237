"""Feeding an approach controller: a target-state filter and a reference visual servo.

Pure numpy / Python, no ROS: :mod:`.estimator` filters the tracker's pinhole positions into a
target state with velocity and covariance; :mod:`.controller` turns that state into a velocity
command that centres the target and closes to a standoff range. ``siamsa_ros`` wraps both.
"""
