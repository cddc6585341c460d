"""rosbag2 bags for the node graph: a crash-tolerant writer (MCAP or sqlite3), recovery of a bag
left by a killed writer, checked reading of any rosbag2 bag (the project's one reading path), and
``/tf`` derived from odometry. No rclpy import here,
so offline tools can use it; the recording node is ``robofish_ros.nodes.recorder``. See docs/bags.md.
"""

from .metadata import BagError, Topic, qos_like, qos_profiles
from .reader import Bag, BagInfo, Record, check_bag, open_bag
from .recover import RecoveryReport, recover
from .tf import add_tf_from_odometry, tf_from_odometry, write_tf_from_odometry
from .writer import BagWriter

__all__ = ["Bag", "BagError", "BagInfo", "BagWriter", "Record", "RecoveryReport", "Topic", "add_tf_from_odometry",
           "check_bag", "open_bag", "qos_like", "qos_profiles", "recover", "tf_from_odometry",
           "write_tf_from_odometry"]
