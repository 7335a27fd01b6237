"""The browser console: a small web server that shows the tracker's image, box and status.

``ros2 run siamsa_ros console`` (or ``siamsa console``). It talks to the tracker only through
its topics and its reset service (docs/operator.md): :mod:`~siamsa_ros.console.bridge` is the
ROS side, :mod:`~siamsa_ros.console.server` the aiohttp side, :mod:`~siamsa_ros.console.requests`
the validation of every request (no ROS, no aiohttp) and ``static/`` the page (plain HTML and
JavaScript, no build step).
"""
