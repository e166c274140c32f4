"""Recording and reading ROS 2 bags in rosbag2's MCAP layout, without rosbag2.

- ``BagRecorder``: record a live graph from inside an rclpy node.
- ``BagWriter``: the bag directory writer it uses (split files, ``storage`` options and presets).
- ``read_bag`` / ``iter_messages`` / ``iter_mcap_ros2_messages`` / ``iter_raw_messages``: read back a bag
  directory (split or not) or a lone MCAP file.
- ``reindex_bag``: rebuild metadata.yaml, and the files cut off by a crash.
- ``convert_bags``: merge, filter, split and recompress bags (``uavtrack bag convert``).
- ``player``, ``playlist``: publish a bag's messages onto the graph; ``info``: its summary.

A library, as rosbag2_py is (the ``uavtrack bag`` verbs are ``cli.bag``): it uses ``ros`` only.
"""

from uavtrack_tools.bag.convert import convert_bags
from uavtrack_tools.bag.convert_options import ConvertError, OutputBag, load_output_options
from uavtrack_tools.bag.mcap_summary import read_metadata
from uavtrack_tools.bag.metadata import (
                     CUSTOM_DATA_RECORD,
                     BagSummary,
                     FileRecord,
                     NotABag,
                     TopicRecord,
                     storage_files,
)
from uavtrack_tools.bag.reader import (
                     BagMessage,
                     iter_mcap_ros2_messages,
                     iter_messages,
                     iter_raw_messages,
                     mcap_statistics,
                     read_bag,
                     read_custom_data,
)
from uavtrack_tools.bag.recorder import BagRecorder
from uavtrack_tools.bag.reindex import ReindexResult, reindex_bag
from uavtrack_tools.bag.storage import PRESETS, BagStorage, McapWriterOptions, StorageError, bag_storage
from uavtrack_tools.bag.writer import BagExists, BagWriter

__all__ = [
    "CUSTOM_DATA_RECORD", "PRESETS", "BagExists", "BagMessage", "BagRecorder", "BagStorage", "BagSummary",
    "BagWriter", "ConvertError", "FileRecord", "McapWriterOptions", "NotABag", "OutputBag", "ReindexResult",
    "StorageError", "TopicRecord", "bag_storage", "convert_bags", "iter_mcap_ros2_messages", "iter_messages",
    "iter_raw_messages", "load_output_options", "mcap_statistics", "read_bag", "read_custom_data", "read_metadata",
    "reindex_bag", "storage_files",
]
