"""rosbag2 ``metadata.yaml`` (rosbag2_bagfile_information, version 9 as Jazzy writes it): model,
writer (yaml-cpp layout, key order of rosbag2) and a tolerant loader (versions 4..9)."""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

from .definitions import parse_qos_profiles, qos_yaml_lines

METADATA_FILE = 'metadata.yaml'
VERSION = 9


@dataclass
class TopicInfo:
    """One entry of ``topics_with_message_count`` (plus the schema text when read from the MCAP)."""

    name: str
    type: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: List[Dict[str, object]] = field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0
    definition: str = ''             # full ros2msg text (MCAP schema), not in metadata.yaml
    definition_encoding: str = 'ros2msg'


@dataclass
class BagMetadata:
    version: int = VERSION
    storage_identifier: str = 'mcap'
    relative_file_paths: List[str] = field(default_factory=list)
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0
    topics: List[TopicInfo] = field(default_factory=list)
    compression_format: str = ''
    compression_mode: str = ''
    custom_data: Dict[str, str] = field(default_factory=dict)
    ros_distro: str = 'jazzy'
    file_message_counts: Dict[str, int] = field(default_factory=dict)

    def topic(self, name: str) -> Optional[TopicInfo]:
        return next((t for t in self.topics if t.name == name), None)


def _q(s: str) -> str:
    """A YAML scalar: plain when safe (as yaml-cpp writes names), else double quoted."""
    if s == '':
        return '""'
    safe = all(c.isalnum() or c in '/_.-' for c in s) and not s[0] in '-.' and s.lower() not in (
        'true', 'false', 'null', 'yes', 'no', 'on', 'off', '~')
    try:
        float(s)
        safe = False
    except ValueError:
        pass
    return s if safe else json.dumps(s)


def render(meta: BagMetadata) -> str:
    """``metadata.yaml`` text in rosbag2's layout (top-level key ``rosbag2_bagfile_information``)."""
    L = ['rosbag2_bagfile_information:',
         f'  version: {meta.version}',
         f'  storage_identifier: {_q(meta.storage_identifier)}',
         '  duration:', f'    nanoseconds: {int(meta.duration_ns)}',
         '  starting_time:', f'    nanoseconds_since_epoch: {int(meta.starting_time_ns)}',
         f'  message_count: {int(meta.message_count)}']
    if meta.topics:
        L.append('  topics_with_message_count:')
        for t in meta.topics:
            L += ['    - topic_metadata:',
                  f'        name: {_q(t.name)}',
                  f'        type: {_q(t.type)}',
                  f'        serialization_format: {_q(t.serialization_format)}']
            if t.offered_qos_profiles:
                L.append('        offered_qos_profiles:')
                L += qos_yaml_lines(t.offered_qos_profiles, indent=10)
            else:
                L.append('        offered_qos_profiles: []')
            L += [f'        type_description_hash: {_q(t.type_description_hash)}',
                  f'      message_count: {int(t.message_count)}']
    else:
        L.append('  topics_with_message_count: []')
    L += [f'  compression_format: {_q(meta.compression_format)}',
          f'  compression_mode: {_q(meta.compression_mode)}']
    L.append('  relative_file_paths:' if meta.relative_file_paths else '  relative_file_paths: []')
    L += [f'    - {_q(p)}' for p in meta.relative_file_paths]
    if meta.relative_file_paths:
        L.append('  files:')
        for p in meta.relative_file_paths:
            L += [f'    - path: {_q(p)}', '      starting_time:',
                  f'        nanoseconds_since_epoch: {int(meta.starting_time_ns)}',
                  '      duration:', f'        nanoseconds: {int(meta.duration_ns)}',
                  f'      message_count: {int(meta.file_message_counts.get(p, meta.message_count))}']
    else:
        L.append('  files: []')
    if meta.custom_data:
        L.append('  custom_data:')
        L += [f'    {_q(str(k))}: {json.dumps(str(v))}' for k, v in meta.custom_data.items()]
    else:
        L.append('  custom_data: ~')
    L.append(f'  ros_distro: {_q(meta.ros_distro)}')
    return '\n'.join(L) + '\n'


def write(bag_dir: Path, meta: BagMetadata) -> Path:
    """Write ``metadata.yaml`` atomically (a reader never sees half a file, even after SIGKILL)."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + '.tmp')
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write(render(meta))
        f.flush()
    os.replace(tmp, path)
    return path


class MetadataError(ValueError):
    pass


def _int(d, *keys, default=0) -> int:
    for k in keys:
        if not isinstance(d, dict):
            return default
        d = d.get(k)
    try:
        return int(d)
    except (TypeError, ValueError):
        return default


def load(path: Path) -> BagMetadata:
    """Parse a rosbag2 ``metadata.yaml`` (any version 4..9); raises :class:`MetadataError` if malformed."""
    import yaml
    try:
        doc = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise MetadataError(f'{path}: not a readable YAML file ({str(exc).splitlines()[0]})') from exc
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise MetadataError(f'{path}: no rosbag2_bagfile_information mapping')
    meta = BagMetadata(
        version=_int(info, 'version'),
        storage_identifier=str(info.get('storage_identifier', '')),
        relative_file_paths=[str(p) for p in (info.get('relative_file_paths') or [])],
        starting_time_ns=_int(info, 'starting_time', 'nanoseconds_since_epoch'),
        duration_ns=_int(info, 'duration', 'nanoseconds'),
        message_count=_int(info, 'message_count'),
        compression_format=str(info.get('compression_format') or ''),
        compression_mode=str(info.get('compression_mode') or ''),
        custom_data={str(k): str(v) for k, v in (info.get('custom_data') or {}).items()},
        ros_distro=str(info.get('ros_distro') or ''),
    )
    for entry in info.get('topics_with_message_count') or []:
        tm = entry.get('topic_metadata', {}) if isinstance(entry, dict) else {}
        if not tm.get('name'):
            continue
        meta.topics.append(TopicInfo(
            name=str(tm['name']), type=str(tm.get('type', '')),
            serialization_format=str(tm.get('serialization_format', 'cdr')),
            offered_qos_profiles=parse_qos_profiles(tm.get('offered_qos_profiles')),
            type_description_hash=str(tm.get('type_description_hash') or ''),
            message_count=_int(entry, 'message_count')))
    for f in info.get('files') or []:
        if isinstance(f, dict) and 'path' in f:
            meta.file_message_counts[str(f['path'])] = _int(f, 'message_count')
    return meta
