"""rosbag2 (Jazzy, MCAP storage) bag directories: writer, damage-tolerant reader, definitions/QoS.

ROS-free (rclpy is not imported here; the nodes in ``wmm_sim.nodes.recorder``/``player`` use this).
"""
from .definitions import (DefinitionError, default_qos_dict, dump_qos_profiles, full_message_definition,
                          parse_qos_profiles, qos_profile_dict, type_hash)
from .metadata import BagMetadata, TopicInfo
from .reader import BagError, BagMessage, BagReader
from .upgrade import upgrader, upgraders
from .writer import BagWriteError, BagWriter, repair

__all__ = ['BagError', 'BagMessage', 'BagMetadata', 'BagReader', 'BagWriteError', 'BagWriter',
           'DefinitionError', 'TopicInfo', 'default_qos_dict', 'dump_qos_profiles',
           'full_message_definition', 'parse_qos_profiles', 'qos_profile_dict', 'repair', 'type_hash',
           'upgrader', 'upgraders']
