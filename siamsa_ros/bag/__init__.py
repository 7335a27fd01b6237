"""rosbag2 (MCAP) tools: a UAMT-layout sequence to a bag, replay into a live node, scoring.

``io`` (topics, messages, writer, reader), ``sequence`` (a sequence to a bag), ``replay``
(into a live node), ``record`` (what a replay saw, to a bag or a result file), ``score`` (OPE
metrics and position errors of a recording) and ``plot`` (the position figure).

Bags are rosbag2 directories (``metadata.yaml`` + one ``.mcap`` file) written and read with the
pure-Python ``rosbags`` package; messages are built and parsed with rclpy's own types, so the
bytes in a bag are exactly what rclpy publishes (a replayer publishes them unchanged).

Topics of a bag made by :func:`from_sequence` (the node's default names, so no remapping):

=============================  ===============================  =================================
``/image_raw/compressed``      ``sensor_msgs/CompressedImage``  the sequence's JPEG bytes, as is
``/image_raw`` (``--raw``)     ``sensor_msgs/Image``            ``bgr8`` pixels of ``cv2.imread``
``/camera_info``               ``sensor_msgs/CameraInfo``       one per frame, same stamp
``/siamsa_tracker/init_box``   ``geometry_msgs/PolygonStamped`` once, stamped with frame 0
``/ground_truth/bbox``         ``geometry_msgs/PolygonStamped`` one per frame (NaN: no target)
``/ground_truth/position``     ``geometry_msgs/PointStamped``   per frame, when the dataset has
                                                                 3-D truth (simulated sequences)
=============================  ===============================  =================================

Simulated sequences (``siamsa sim approach``) carry ``truth/<video>.csv`` (the object centre in
the camera optical frame, m) and ``truth/<video>.json`` (intrinsics); their position becomes
``/ground_truth/position`` and, without ``--camera-info``, their intrinsics the CameraInfo.
"""

from siamsa_ros.bag.io import (CAMERA_INFO_TOPIC, COMPRESSED_TOPIC, DEFAULT_NODE,  # noqa: F401
                               FRAME_ID, GROUND_TRUTH_POSITION_TOPIC, GROUND_TRUTH_TOPIC,
                               IMAGE_TOPIC, IMAGE_TYPES, OUTPUT_TYPES, OUTPUTS, START_STAMP_NS,
                               BagError, BagMessage, BagWriter, box_polygon, camera_info_msg,
                               default_intrinsics, deserialize, init_topic, message_class,
                               output_topic, parse_camera_info, polygon_box, read_bag,
                               set_stamp, shift_stamp)
from siamsa_ros.bag.plot import plot_position_errors  # noqa: F401
from siamsa_ros.bag.record import write_record, write_results_file  # noqa: F401
from siamsa_ros.bag.replay import ReplayResult, replay  # noqa: F401
from siamsa_ros.bag.score import evaluate, position_errors, recorded_boxes  # noqa: F401
from siamsa_ros.bag.sequence import from_sequence  # noqa: F401
