"""rosbag2-compatible MCAP bags: write (the ``recorder`` node), read, summarise, repair.

A bag is a directory with ``metadata.yaml`` (rosbag2 metadata version 9, storage ``mcap``) and
``<name>_0.mcap`` (profile ``ros2``, ``ros2msg`` schemas with every dependency, ``cdr``
messages, channel metadata ``offered_qos_profiles``, chunk indexes and statistics), as rosbag2
writes it; rosbag2, rosbags, Foxglove and the ``mcap`` reader open it unchanged.

- :mod:`.writer`: :class:`~.writer.BagWriter` (over ``mcap.writer.Writer``);
- :mod:`.schemas`: message definitions and RIHS01 type hashes from the installed ``.msg``/
  ``.json`` files;
- :mod:`.metadata`: metadata.yaml and QoS profile records;
- :mod:`.reader`: :func:`~.reader.open_bag`, :func:`~.reader.read_messages` (decoded, log-time
  order, also for files cut short by SIGKILL);
- :mod:`.tables`: frequency timeline, COM trajectory and per-cycle table as numpy arrays;
- :mod:`.repair`: :func:`~.repair.repair_bag`, rebuilds summary and metadata.yaml after SIGKILL.

None of these modules imports rclpy (only the recorder node does).
"""

from .metadata import BagMetadata, QosProfile, TopicInfo, read_metadata, write_metadata
from .reader import Bag, BagMessage, open_bag, read_messages, resolve_topic
from .repair import repair_bag
from .tables import clock_map, com_trajectory, cycle_table, frequency_timeline, sim_time
from .writer import BagWriter

__all__ = [
    "Bag", "BagMessage", "BagMetadata", "BagWriter", "QosProfile", "TopicInfo", "clock_map",
    "com_trajectory", "cycle_table", "frequency_timeline", "open_bag", "read_messages",
    "read_metadata", "repair_bag", "resolve_topic", "sim_time", "write_metadata",
]
