"""rosbag2-compatible MCAP bags: write, read, scan, reindex (no rosbag2 needed).

>>> from jem_msgs_py.bag import BagWriter, BagReader
"""

from jem_msgs_py.bag.errors import BagError
from jem_msgs_py.bag.metadata import TopicInfo
from jem_msgs_py.bag.reader import BagReader, ScanResult, locate, scan
from jem_msgs_py.bag.writer import BagWriter

__all__ = ["BagError", "BagReader", "BagWriter", "ScanResult", "TopicInfo", "locate", "scan"]
