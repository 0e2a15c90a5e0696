"""Check the ``--params-file`` arguments of a node before rcl parses them.

rcl's own parser reports a malformed file as an ``RCLError`` from deep inside ``rclpy.init`` (a
traceback naming parse.c); this check gives one line naming the file, the line and the problem, so
``main()`` can print it and exit non-zero. Values (types, ranges) are checked later by the node's
parameter declarations (typed, ranged descriptors), which ``main()`` also reports in one line.
"""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional, Sequence


def params_files(argv: Sequence[str]) -> List[str]:
    """The files given as ``--params-file F`` inside ``--ros-args`` sections of ``argv``."""
    out: List[str] = []
    in_ros = False
    it = iter(list(argv))
    for arg in it:
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file':
            path = next(it, None)
            if path is not None:
                out.append(path)
    return out


def check_params_file(path: str) -> Optional[str]:
    """None if ``path`` is a readable ROS 2 parameter file, else one sentence saying what is wrong."""
    import yaml
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        return f'params file {path}: cannot read it ({exc.strerror or exc})'
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        return f'params file {path}: malformed YAML{where}: {problem}'
    if data is None:
        return None                        # an empty file sets nothing (rcl accepts it too)
    if not isinstance(data, dict):
        return f'params file {path}: top level must be a mapping of node names, got {type(data).__name__}'
    return _check_entries(path, data, '')


def _check_entries(path: str, data: dict, prefix: str) -> Optional[str]:
    # node names may be nested under namespaces: {ns: {node: {ros__parameters: {...}}}}
    for node, body in data.items():
        name = f'{prefix}{node}'
        if not isinstance(body, dict):
            return f'params file {path}: entry {name!r} must contain a ros__parameters mapping'
        if 'ros__parameters' in body:
            if not isinstance(body['ros__parameters'], dict):
                return (f'params file {path}: {name}.ros__parameters must be a mapping, '
                        f'got {type(body["ros__parameters"]).__name__}')
            continue
        err = _check_entries(path, body, name + '/')
        if err:
            return err
    return None


def check_argv(argv: Sequence[str]) -> Optional[str]:
    """The first problem of any ``--params-file`` in ``argv`` (None if all are usable)."""
    for path in params_files(argv):
        err = check_params_file(path)
        if err:
            return err
    return None
