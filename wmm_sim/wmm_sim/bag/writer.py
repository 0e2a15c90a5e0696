"""rosbag2 directory writer: one ``<dir>_0.mcap`` (ros2 profile, ros2msg schemas, cdr messages, the
channel metadata rosbag2 writes) plus ``metadata.yaml`` -- what ``ros2 bag record -s mcap`` makes on Jazzy.

Crash safety: messages go into MCAP chunks; :meth:`BagWriter.flush` closes the chunk in progress and
flushes the file, and rewrites ``metadata.yaml`` (written first at open). A process killed with SIGKILL
therefore leaves a bag readable up to its last flushed chunk (no summary section; readers scan).
"""
from __future__ import annotations

import struct
import threading
from pathlib import Path
from typing import Dict, Iterable, List, Optional

from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer

from . import metadata as md
from .definitions import dump_qos_profiles, full_message_definition, type_hash

try:  # the library identifier goes into the MCAP header (free-form)
    from importlib.metadata import version as _version
    _LIBRARY = f'wmm_sim.bag (python mcap {_version("mcap")})'
except Exception:  # pragma: no cover - metadata missing in odd installs
    _LIBRARY = 'wmm_sim.bag'

DEFAULT_CHUNK_SIZE = 786432  # libmcap's default chunk size, as rosbag2 uses it


class BagWriteError(RuntimeError):
    pass


_MESSAGE_HEAD = struct.Struct('<BQHIQQ')   # MCAP Message record: opcode, length, channel, sequence, 2 times
_MESSAGE_OPCODE = 0x05


class _ChunkAppender:
    """``mcap.writer.Writer.add_message`` (mcap 1.6.0) for a chunked writer, without its per-message
    record objects and 7 small writes: ~25 us a message there, the largest part of the composed recorder's
    cost after serialisation (issue 15). It keeps the Writer's own state - statistics, the open chunk's
    times and message index, its chunk finalisation - through the Writer's private attributes, so
    ``test_bag_writer_fast_path`` checks that both paths write the same file byte for byte; with another
    mcap version (attributes missing) BagWriter uses ``add_message``."""

    def __init__(self, w: Writer) -> None:
        self._stats = w._Writer__statistics
        self._chunk = w._Writer__chunk_builder
        self._chunk_size = w._Writer__chunk_size
        self._finalize = w._Writer__maybe_finalize_chunk
        if self._chunk is None:
            raise AttributeError('unchunked writer')

    def add(self, channel: int, log_time: int, data, publish_time: int) -> None:
        st = self._stats
        if st.message_count == 0 or log_time < st.message_start_time:
            st.message_start_time = log_time
        if log_time > st.message_end_time:
            st.message_end_time = log_time
        st.channel_message_counts[channel] += 1
        st.message_count += 1
        cb = self._chunk
        if cb.num_messages == 0 or log_time < cb.message_start_time:
            cb.message_start_time = log_time
        if log_time > cb.message_end_time:
            cb.message_end_time = log_time
        buf = cb.record_writer._buffer        # replaced when a chunk ends: fetched per message
        index = cb.message_indices.get(channel)
        if index is None:
            index = cb.message_indices[channel] = MessageIndex(channel_id=channel, records=[])
        index.records.append((log_time, buf.tell()))
        cb.num_messages += 1
        buf.write(_MESSAGE_HEAD.pack(_MESSAGE_OPCODE, 22 + len(data), channel, 0, log_time, publish_time))
        buf.write(data)
        if buf.tell() > self._chunk_size:
            self._finalize()


class BagWriter:
    """Write a rosbag2 MCAP bag directory.

    ``BagWriter(path).add_topic('/x', 'std_msgs/msg/String', qos)`` then ``write('/x', t_ns, cdr)``;
    ``flush()`` periodically, ``close()`` at the end (or use as a context manager).
    """

    def __init__(self, bag_dir, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 custom_data: Optional[Dict[str, str]] = None, ros_distro: str = 'jazzy',
                 fast_path: bool = True):
        self.path = Path(bag_dir)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagWriteError(f'bag directory {self.path} already exists and is not empty')
        self.path.mkdir(parents=True, exist_ok=True)
        self.file_name = f'{self.path.name}_0.mcap'
        self._lock = threading.Lock()
        self._file = open(self.path / self.file_name, 'wb')
        self._mcap = Writer(self._file, chunk_size=int(chunk_size), compression=CompressionType.NONE)
        self._mcap.start(profile='ros2', library=_LIBRARY)
        self._mcap.add_metadata('rosbag2', {'ROS_DISTRO': ros_distro})
        self._append = None
        if fast_path:
            try:
                self._append = _ChunkAppender(self._mcap).add
            except AttributeError:       # another mcap version: its own add_message
                self._append = None
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self._topics: Dict[str, md.TopicInfo] = {}
        self._meta = md.BagMetadata(relative_file_paths=[self.file_name], custom_data=dict(custom_data or {}),
                                    ros_distro=ros_distro)
        self._t_min: Optional[int] = None
        self._t_max: Optional[int] = None
        self._count = 0
        self._closed = False
        self._write_metadata()

    # -- topics --------------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, offered_qos_profiles: Iterable[Dict] = (),
                  type_description_hash: Optional[str] = None, definition: Optional[str] = None,
                  serialization_format: str = 'cdr') -> md.TopicInfo:
        """Register a topic (schema + channel). Definition/hash default to the installed ones."""
        with self._lock:
            if name in self._topics:
                return self._topics[name]
            if definition is None:
                definition = full_message_definition(type_name)
            if not type_description_hash:
                type_description_hash = type_hash(type_name)
            profiles = [dict(p) for p in offered_qos_profiles]
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                schema_id = self._mcap.register_schema(type_name, 'ros2msg', definition.encode('utf-8'))
                self._schemas[type_name] = schema_id
            self._channels[name] = self._mcap.register_channel(
                name, serialization_format, schema_id,
                {'offered_qos_profiles': dump_qos_profiles(profiles),
                 'topic_type_hash': type_description_hash})
            info = md.TopicInfo(name=name, type=type_name, serialization_format=serialization_format,
                                offered_qos_profiles=profiles, type_description_hash=type_description_hash,
                                definition=definition)
            self._topics[name] = info
            self._meta.topics.append(info)
            return info

    @property
    def topics(self) -> Dict[str, md.TopicInfo]:
        return dict(self._topics)

    def counts(self) -> Dict[str, int]:
        return {n: t.message_count for n, t in self._topics.items()}

    # -- messages ------------------------------------------------------------------------------
    def write(self, topic: str, log_time_ns: int, data: bytes, publish_time_ns: Optional[int] = None) -> None:
        with self._lock:
            if self._closed:
                raise BagWriteError(f'bag {self.path} is closed')
            channel = self._channels.get(topic)
            if channel is None:
                raise BagWriteError(f'topic {topic} was not added to bag {self.path}')
            t = int(log_time_ns)
            self._add(channel, self._topics[topic], t, data, t if publish_time_ns is None else int(publish_time_ns))

    def _add(self, channel: int, info: md.TopicInfo, t: int, data, pt: int) -> None:
        """One message into the MCAP and the bag's counters (the caller holds the lock, checked open)."""
        if self._append is not None:
            self._append(channel, t, data, pt)
        else:
            self._mcap.add_message(channel, log_time=t, data=bytes(data), publish_time=pt)
        info.message_count += 1
        self._count += 1
        if self._t_min is None or t < self._t_min:
            self._t_min = t
        if self._t_max is None or t > self._t_max:
            self._t_max = t

    def writer_for(self, topic: str):
        """``write`` bound to one added topic: ``f(log_time_ns, data, publish_time_ns)`` with the same
        checks and bookkeeping, its channel and counters looked up once (the composed recorder's path,
        13 messages a step)."""
        with self._lock:
            channel = self._channels.get(topic)
            if channel is None:
                raise BagWriteError(f'topic {topic} was not added to bag {self.path}')
            info = self._topics[topic]
        add, lock = self._add, self._lock

        def write(t: int, data, pt: int) -> None:
            with lock:
                if self._closed:
                    raise BagWriteError(f'bag {self.path} is closed')
                add(channel, info, t, data, pt)
        return write

    def set_custom_data(self, key: str, value: str) -> None:
        with self._lock:
            self._meta.custom_data[str(key)] = str(value)

    # -- persistence ---------------------------------------------------------------------------
    def _write_metadata(self) -> None:
        m = self._meta
        m.message_count = self._count
        m.starting_time_ns = self._t_min or 0
        m.duration_ns = (self._t_max - self._t_min) if self._t_min is not None else 0
        m.file_message_counts = {self.file_name: self._count}
        md.write(self.path, m)

    def flush(self) -> None:
        """Close the chunk in progress, flush the MCAP file and rewrite metadata.yaml."""
        with self._lock:
            if self._closed:
                return
            self._mcap.flush()
            self._write_metadata()

    def close(self) -> md.BagMetadata:
        """Write the MCAP summary/footer and the final metadata.yaml. Idempotent."""
        with self._lock:
            if not self._closed:
                self._closed = True
                try:
                    self._mcap.finish()
                finally:
                    self._file.close()
                    self._write_metadata()
            return self._meta

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def topic_list(writer: BagWriter) -> List[str]:
    return sorted(writer.topics)


def repair(src, dst, custom_data: Optional[Dict[str, str]] = None):
    """Copy the healthy part of bag ``src`` into a new, properly closed bag ``dst`` (with summary and
    exact metadata.yaml), like ``ros2 bag reindex`` for a recording that was killed. Returns the
    :class:`~wmm_sim.bag.metadata.BagMetadata` of ``dst``."""
    from .reader import BagReader
    reader = BagReader(src)
    data = reader.custom_data
    data.update(custom_data or {})
    with BagWriter(dst, custom_data=data) as writer:
        for name in sorted(reader.topics):
            t = reader.topics[name]
            writer.add_topic(name, t.type, t.offered_qos_profiles, t.type_description_hash or None,
                             t.definition or None, t.serialization_format)
        for m in reader.messages():
            writer.write(m.topic, m.log_time_ns, m.data, m.publish_time_ns)
    return writer.close()
