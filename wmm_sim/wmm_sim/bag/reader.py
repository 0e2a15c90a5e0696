"""rosbag2 MCAP bag reader that copes with damaged bags.

Reads bags written by :class:`~wmm_sim.bag.writer.BagWriter` and by ``ros2 bag record -s mcap`` (Jazzy):
a bag directory (``metadata.yaml`` + ``*.mcap``), or a single ``.mcap`` file. Messages are read by a
sequential scan of the MCAP records (no summary needed), so a bag whose recorder was killed (no
summary/footer, truncated last record) or whose tail is corrupt yields every message before the damage;
:attr:`BagReader.damage` then names the problem. Unusable input raises :class:`BagError` with one
clear sentence (no MCAP magic, no bag files, unsupported storage ...).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, Iterable, Iterator, List, NamedTuple, Optional, Tuple

from mcap.exceptions import EndOfFile, InvalidMagic
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader

from . import metadata as md
from .definitions import parse_qos_profiles


class BagError(RuntimeError):
    """A bag that cannot be read at all; the message names the problem."""


class BagMessage(NamedTuple):
    topic: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class _FileScan:
    path: Path
    complete: bool = False
    damage: Optional[str] = None


def _describe(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]


class BagReader:
    """Open a bag: ``BagReader(path)``; :attr:`topics`, :meth:`messages`, :meth:`decoded`."""

    def __init__(self, path):
        self.path = Path(path)
        self.metadata: Optional[md.BagMetadata] = None
        self.metadata_problem: Optional[str] = None
        if not self.path.exists():
            raise BagError(f'bag {self.path} does not exist')
        self.files = self._find_files()
        self._schemas: Dict[Tuple[int, int], Schema] = {}
        self._channels: Dict[Tuple[int, int], Channel] = {}
        self.topics: Dict[str, md.TopicInfo] = {}
        self._scans: List[_FileScan] = []
        self.start_ns: Optional[int] = None
        self.end_ns: Optional[int] = None
        self._index()

    # -- opening ---------------------------------------------------------------------------------
    def _find_files(self) -> List[Path]:
        if self.path.is_file():
            if self.path.name == md.METADATA_FILE:
                self.path = self.path.parent
            else:
                return [self.path]
        meta_path = self.path / md.METADATA_FILE
        files: List[Path] = []
        if meta_path.is_file():
            try:
                self.metadata = md.load(meta_path)
            except md.MetadataError as exc:
                self.metadata_problem = str(exc)
        if self.metadata is not None:
            if self.metadata.storage_identifier not in ('mcap', ''):
                raise BagError(f'bag {self.path} uses storage {self.metadata.storage_identifier!r}; '
                               'only mcap bags are supported (ros2 bag convert it to mcap)')
            if self.metadata.compression_mode.lower() in ('file', 'message'):
                raise BagError(f'bag {self.path} uses {self.metadata.compression_mode} compression '
                               f'({self.metadata.compression_format}); record with chunk compression '
                               'or decompress it first')
            files = [self.path / p for p in self.metadata.relative_file_paths if (self.path / p).is_file()]
        if not files:
            files = sorted(self.path.glob('*.mcap'))
        if not files:
            why = f' ({self.metadata_problem})' if self.metadata_problem else ''
            raise BagError(f'bag {self.path} has no .mcap file{why}')
        return files

    def _records(self, file_index: int, scan: _FileScan) -> Iterator[object]:
        """Every record of one file in order; stops (and records the damage) at the first bad byte."""
        path = self.files[file_index]
        try:
            f = open(path, 'rb')
        except OSError as exc:
            raise BagError(f'cannot open {path}: {_describe(exc)}') from exc
        with f:
            reader = StreamReader(f, validate_crcs=True)
            it = iter(reader.records)
            n = 0
            while True:
                try:
                    rec = next(it)
                except StopIteration:
                    scan.complete = True
                    return
                except Exception as exc:  # noqa: BLE001 - any parse error means: damaged from here on
                    if n == 0:
                        why = ('wrong magic bytes' if isinstance(exc, InvalidMagic) else
                               'too short' if isinstance(exc, (EndOfFile, EOFError, struct.error)) else
                               _describe(exc))
                        raise BagError(f'{path} is not a readable MCAP file ({why})') from exc
                    what = ('the file ends in the middle of a record (truncated)'
                            if isinstance(exc, (EndOfFile, EOFError, struct.error)) else _describe(exc))
                    scan.damage = f'{path.name} is damaged after byte {f.tell()}: {what}'
                    return
                n += 1
                if isinstance(rec, Footer):
                    scan.complete = True
                yield rec

    def _index(self) -> None:
        """One pass over every file: schemas, channels, counts, time range, damage."""
        meta_topics = {t.name: t for t in (self.metadata.topics if self.metadata else [])}
        counts: Dict[str, int] = {}
        for i in range(len(self.files)):
            scan = _FileScan(self.files[i])
            self._scans.append(scan)
            for rec in self._records(i, scan):
                if isinstance(rec, Schema):
                    self._schemas[(i, rec.id)] = rec
                elif isinstance(rec, Channel):
                    self._channels[(i, rec.id)] = rec
                    self._add_topic(i, rec, meta_topics)
                elif isinstance(rec, Message):
                    ch = self._channels.get((i, rec.channel_id))
                    if ch is None:
                        continue
                    counts[ch.topic] = counts.get(ch.topic, 0) + 1
                    t = rec.log_time
                    self.start_ns = t if self.start_ns is None else min(self.start_ns, t)
                    self.end_ns = t if self.end_ns is None else max(self.end_ns, t)
            if not scan.complete and scan.damage is None:
                scan.damage = (f'{self.files[i].name} has no MCAP footer/summary: the recording was '
                               'interrupted (read up to its last complete record)')
        for name, info in self.topics.items():
            info.message_count = counts.get(name, 0)

    def _add_topic(self, file_index: int, ch: Channel, meta_topics: Dict[str, md.TopicInfo]) -> None:
        if ch.topic in self.topics:
            return
        schema = self._schemas.get((file_index, ch.schema_id))
        type_name = schema.name if schema else (meta_topics[ch.topic].type if ch.topic in meta_topics else '')
        qos = parse_qos_profiles(ch.metadata.get('offered_qos_profiles', ''))
        meta = meta_topics.get(ch.topic)
        if not qos and meta is not None:
            qos = meta.offered_qos_profiles
        self.topics[ch.topic] = md.TopicInfo(
            name=ch.topic, type=type_name, serialization_format=ch.message_encoding,
            offered_qos_profiles=qos,
            type_description_hash=(ch.metadata.get('topic_type_hash', '')
                                   or (meta.type_description_hash if meta else '')),
            definition=schema.data.decode('utf-8', errors='replace') if schema else '',
            definition_encoding=schema.encoding if schema else '')

    # -- queries ---------------------------------------------------------------------------------
    @property
    def damage(self) -> Optional[str]:
        """None for a healthy bag, else what is wrong (the healthy part is still readable)."""
        problems = [s.damage for s in self._scans if s.damage]
        if self.metadata_problem:
            problems.insert(0, self.metadata_problem)
        return '; '.join(problems) if problems else None

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def custom_data(self) -> Dict[str, str]:
        return dict(self.metadata.custom_data) if self.metadata else {}

    def require_topics(self, names: Iterable[str]) -> None:
        missing = [n for n in names if n not in self.topics]
        if missing:
            have = ', '.join(sorted(self.topics)) or 'none'
            raise BagError(f'bag {self.path} lacks topic(s) {", ".join(missing)} (it has: {have})')

    def messages(self, topics: Optional[Iterable[str]] = None, start_ns: Optional[int] = None,
                 end_ns: Optional[int] = None) -> Iterator[BagMessage]:
        """Messages in file order (= receive order for rosbag2), optionally filtered by topic/log time."""
        wanted = set(topics) if topics is not None else None
        for i in range(len(self.files)):
            channels: Dict[int, Channel] = {}
            for rec in self._records(i, _FileScan(self.files[i])):
                if isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None or (wanted is not None and ch.topic not in wanted):
                        continue
                    if start_ns is not None and rec.log_time < start_ns:
                        continue
                    if end_ns is not None and rec.log_time > end_ns:
                        continue
                    yield BagMessage(ch.topic, rec.log_time, rec.publish_time, rec.data)

    def decoder(self, topic: str) -> Callable[[bytes], object]:
        """A CDR decoder for ``topic`` built from the bag's own schema (no installed types needed)."""
        from mcap_ros2._dynamic import generate_dynamic
        info = self.topics.get(topic)
        if info is None:
            raise BagError(f'bag {self.path} has no topic {topic}')
        if info.definition_encoding != 'ros2msg' or not info.definition:
            raise BagError(f'topic {topic} ({info.type}) has no ros2msg schema in the bag')
        try:
            types = generate_dynamic(info.type, info.definition)
        except Exception as exc:  # noqa: BLE001
            raise BagError(f'schema of {topic} ({info.type}) does not parse: {_describe(exc)}') from exc
        return types[info.type]

    def decoded(self, topics: Optional[Iterable[str]] = None) -> Iterator[Tuple[BagMessage, object]]:
        """(message, decoded object) pairs; objects have the message's fields as attributes."""
        decoders: Dict[str, Callable[[bytes], object]] = {}
        for msg in self.messages(topics):
            dec = decoders.get(msg.topic)
            if dec is None:
                dec = decoders[msg.topic] = self.decoder(msg.topic)
            yield msg, dec(msg.data)

    def summary(self) -> str:
        """A ``ros2 bag info``-like text."""
        dur = ((self.end_ns or 0) - (self.start_ns or 0)) / 1e9
        lines = [f'bag: {self.path}', f'files: {", ".join(f.name for f in self.files)}',
                 f'duration: {dur:.3f} s, messages: {self.message_count}']
        for name in sorted(self.topics):
            t = self.topics[name]
            lines.append(f'  {name}  [{t.type}]  {t.message_count} msgs')
        if self.damage:
            lines.append(f'damage: {self.damage}')
        return '\n'.join(lines)
