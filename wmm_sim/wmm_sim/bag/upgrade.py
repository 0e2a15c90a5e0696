"""Recorded CDR of an older message definition, made readable by the installed one.

The player and the replay publish a bag's CDR bytes as they are (raw publishers), so a message whose
definition grew since the bag was recorded would fail to deserialize at every subscriber (Fast CDR
runs off the end). The one such change so far:

- ``wmm_msgs/WheelEncoders`` gained a trailing ``bool valid`` (issue 14: a faulted base board's samples
  are published marked invalid instead of dropped). A bag recorded before has no such field; its
  readings were all valid (a faulted board's samples were not published then), so ``valid = true``
  is appended: one byte 0x01 (a trailing bool needs no alignment; rmw_fastrtps writes exactly that).

Whether a topic needs it is read from the bag's own schema (the MCAP ``ros2msg`` text). ROS-free.
"""
from __future__ import annotations

import re
from typing import Callable, Dict, Optional

from .definitions import DELIMITER

Upgrade = Callable[[bytes], bytes]
_VALID_FIELD = re.compile(r'^\s*bool\s+valid\b', re.M)


def _append_valid_true(data: bytes) -> bytes:
    return bytes(data) + b'\x01'


def upgrader(type_name: str, definition: str) -> Optional[Upgrade]:
    """The function that makes a recorded message of ``type_name`` (bag schema text ``definition``)
    readable by the installed definition, or None when it already is (or the schema is unknown)."""
    if type_name in ('wmm_msgs/msg/WheelEncoders', 'wmm_msgs/WheelEncoders') and definition:
        own = definition.split(DELIMITER, 1)[0]          # the type's own text, not its dependencies'
        if not _VALID_FIELD.search(own):
            return _append_valid_true
    return None


def upgraders(reader) -> Dict[str, Upgrade]:
    """topic -> upgrade for every topic of a BagReader recorded with an older definition."""
    out: Dict[str, Upgrade] = {}
    for topic, info in reader.topics.items():
        fn = upgrader(info.type, info.definition)
        if fn is not None:
            out[topic] = fn
    return out
