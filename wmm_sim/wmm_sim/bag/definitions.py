"""Message definitions, type hashes and QoS text exactly as rosbag2 (Jazzy) writes them into a bag.

- :func:`full_message_definition` is rosbag2_cpp's ``LocalMessageDefinitionSource::get_full_text``:
  the ``.msg`` text of the type, then for every dependency (depth first, each once, in sorted order per
  level) a line of 80 ``=``, ``MSG: <type as written in the field>`` and that type's ``.msg`` text.
  The texts come from the installed share directories (ament index), as rosbag2 reads them.
- :func:`type_hash` is the RIHS01 hash rosidl generated next to the ``.msg`` (``<Name>.json``).
- :func:`qos_profile_dict` / :func:`dump_qos_profiles` render offered QoS profiles the way rosbag2's
  ``serialize_rclcpp_qos_vector`` does for metadata version 9 (policy names as strings).

ROS-free apart from ``ament_index_python`` (no rclpy import).
"""
from __future__ import annotations

import functools
import json
import re
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Set, Tuple

DELIMITER = '=' * 80 + '\n'
PRIMITIVE_TYPES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                             'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
# rosbag2's MSG_FIELD_TYPE_REGEX: the first token of a line (optionally with [..]) followed by space.
_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_TYPE_RE = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:([a-zA-Z][a-zA-Z0-9_]*)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
# RMW_DURATION_INFINITE as rosbag2 prints it
INFINITE_NS = 9223372036854775807


class DefinitionError(LookupError):
    """A message type whose definition is not installed (or whose name is malformed)."""


def split_type(type_name: str) -> Tuple[str, str, str]:
    """``pkg/msg/Name`` or ``pkg/Name`` -> (pkg, 'msg', Name)."""
    m = _TYPE_RE.match(type_name)
    if not m:
        raise DefinitionError(f'message type name {type_name!r} is not of the form pkg/msg/Name')
    return m.group(1), m.group(2) or 'msg', m.group(3)


def _share_dir(package: str) -> Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, LookupError, ValueError) as exc:
        raise DefinitionError(f'package {package!r} is not installed (no share directory)') from exc


@functools.lru_cache(maxsize=None)
def _msg_text(type_name: str) -> str:
    pkg, ns, name = split_type(type_name)
    path = _share_dir(pkg) / ns / f'{name}.msg'
    try:
        return path.read_text(encoding='utf-8')
    except OSError as exc:
        raise DefinitionError(f'no definition for {type_name}: {path} is missing') from exc


def _dependencies(text: str, package: str) -> List[str]:
    deps: Set[str] = set()
    for m in _FIELD_TYPE_RE.finditer(text):
        t = m.group(1)
        if t in PRIMITIVE_TYPES:
            continue
        deps.add(t if '/' in t else f'{package}/{t}')
    return sorted(deps)  # std::set<std::string> order


@functools.lru_cache(maxsize=None)
def full_message_definition(type_name: str) -> str:
    """The concatenated ``ros2msg`` definition rosbag2 stores as the MCAP schema of ``type_name``."""
    seen: Set[str] = set()

    def append(t: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionError(f'recursion too deep resolving the definition of {type_name}')
        text = _msg_text(t)
        out = text
        for dep in _dependencies(text, split_type(t)[0]):
            if dep not in seen:
                seen.add(dep)
                out += '\n' + DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1)
        return out

    return append(type_name, 50)


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """RIHS01 type-description hash of ``type_name`` from the rosidl-generated ``<Name>.json``."""
    pkg, ns, name = split_type(type_name)
    path = _share_dir(pkg) / ns / f'{name}.json'
    try:
        doc = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError) as exc:
        raise DefinitionError(f'no type description for {type_name} ({path})') from exc
    full = f'{pkg}/{ns}/{name}'
    for entry in doc.get('type_hashes', []):
        if entry.get('type_name') == full:
            return entry['hash_string']
    raise DefinitionError(f'{path} has no hash for {full}')


# --- QoS ----------------------------------------------------------------------------------------
def _duration_dict(value) -> Dict[str, int]:
    """rclpy Duration / int ns / dict -> {'sec', 'nsec'} as rmw_time_t."""
    if isinstance(value, dict):
        return {'sec': int(value.get('sec', 0)), 'nsec': int(value.get('nsec', 0))}
    ns = value if isinstance(value, int) else int(getattr(value, 'nanoseconds', 0))
    sec, nsec = divmod(max(ns, 0), 1_000_000_000)
    return {'sec': int(sec), 'nsec': int(nsec)}


def qos_profile_dict(qos) -> Dict[str, object]:
    """An rclpy ``QoSProfile`` as rosbag2's version-9 QoS mapping (policy names lower-case strings)."""
    def name(policy) -> str:
        n = getattr(policy, 'name', str(policy)).lower()
        return n
    return {
        'history': name(qos.history),
        'depth': int(qos.depth),
        'reliability': name(qos.reliability),
        'durability': name(qos.durability),
        'deadline': _duration_dict(qos.deadline),
        'lifespan': _duration_dict(qos.lifespan),
        'liveliness': name(qos.liveliness),
        'liveliness_lease_duration': _duration_dict(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def default_qos_dict(depth: int = 10, reliability: str = 'reliable',
                     durability: str = 'volatile') -> Dict[str, object]:
    """A keep-last profile with infinite durations, as a publisher created with defaults offers."""
    inf = _duration_dict(INFINITE_NS)
    return {'history': 'keep_last', 'depth': depth, 'reliability': reliability, 'durability': durability,
            'deadline': dict(inf), 'lifespan': dict(inf), 'liveliness': 'automatic',
            'liveliness_lease_duration': dict(inf), 'avoid_ros_namespace_conventions': False}


_QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
             'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


def _scalar(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    return str(v)


def qos_yaml_lines(profiles: Sequence[Dict[str, object]], indent: int = 0) -> List[str]:
    """Block-sequence lines (yaml-cpp style) of QoS mappings, each line prefixed by ``indent`` spaces."""
    pad = ' ' * indent
    lines: List[str] = []
    for prof in profiles:
        first = True
        for key in _QOS_KEYS:
            if key not in prof:
                continue
            lead = pad + ('- ' if first else '  ')
            first = False
            val = prof[key]
            if isinstance(val, dict):
                lines.append(f'{lead}{key}:')
                for sub in ('sec', 'nsec'):
                    lines.append(f'{pad}    {sub}: {int(val.get(sub, 0))}')
            else:
                lines.append(f'{lead}{key}: {_scalar(val)}')
    return lines


def dump_qos_profiles(profiles: Sequence[Dict[str, object]]) -> str:
    """The ``offered_qos_profiles`` string of the MCAP channel metadata (``YAML::Dump`` output)."""
    if not profiles:
        return '[]'
    return '\n'.join(qos_yaml_lines(profiles))


_INT_POLICIES = {  # metadata versions <= 8 stored rmw enum integers
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown', 4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown', 4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown', 5: 'best_available'},
}


def parse_qos_profiles(value) -> List[Dict[str, object]]:
    """Offered QoS from a bag (v9 list, or the YAML string of older versions / MCAP channel metadata)."""
    import yaml
    if value is None or value == '':
        return []
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError:
            return []
    if not isinstance(value, list):
        return []
    out = []
    for prof in value:
        if not isinstance(prof, dict):
            continue
        p = dict(prof)
        for key, table in _INT_POLICIES.items():
            if isinstance(p.get(key), int) and not isinstance(p.get(key), bool):
                p[key] = table.get(p[key], 'unknown')
        out.append(p)
    return out


def installed(type_names: Iterable[str]) -> Dict[str, Optional[str]]:
    """type -> None if its definition is installed, else the reason (for clear error messages)."""
    out: Dict[str, Optional[str]] = {}
    for t in type_names:
        try:
            full_message_definition(t)
            out[t] = None
        except DefinitionError as exc:
            out[t] = str(exc)
    return out
