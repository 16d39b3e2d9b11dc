"""rosbag2-compatible MCAP bags: write, read, scan, reindex (no rosbag2 needed).

>>> from jem_msgs_py.bag import BagWriter, BagReader
"""

from jem_msgs_py.bag.errors import BagError
from jem_msgs_py.bag.metadata import TopicInfo
from jem_msgs_py.bag.reader import (
    BagReader,
    DecodedMessage,
    RawMessage,
    ScanResult,
    locate,
    scan,
    verify,
)
from jem_msgs_py.bag.writer import BagWriter

__all__ = [
    "BagError",
    "BagReader",
    "BagWriter",
    "DecodedMessage",
    "RawMessage",
    "ScanResult",
    "TopicInfo",
    "locate",
    "scan",
    "verify",
]
