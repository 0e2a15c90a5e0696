"""wmm_msgs: every message carries a Header, every field documents its unit, and the generated
Python classes match the .msg files (the interfaces the rest of the product is built on)."""
import re
from pathlib import Path

import pytest

MSG_DIR = Path(__file__).resolve().parents[1] / 'msg'
MSGS = sorted(MSG_DIR.glob('*.msg'))
FIELD = re.compile(r'^(?P<type>[\w/]+(\[\d*\])?)\s+(?P<name>\w+)\s*(#\s*(?P<comment>.*))?$')


def _fields(path):
    out = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith('#'):
            continue
        m = FIELD.match(line)
        assert m, f'{path.name}: cannot parse {line!r}'
        out.append((m['type'], m['name'], m['comment'] or ''))
    return out


def test_there_are_messages():
    assert len(MSGS) >= 6


@pytest.mark.parametrize('path', MSGS, ids=[p.stem for p in MSGS])
def test_header_first_and_units_documented(path):
    fields = _fields(path)
    assert fields[0][:2] == ('std_msgs/Header', 'header'), f'{path.name}: first field must be the Header'
    for typ, name, comment in fields[1:]:
        if typ.startswith(('float', 'int', 'uint')):
            assert comment, f'{path.name}: {name} has no comment with its unit/meaning'


@pytest.mark.parametrize('path', MSGS, ids=[p.stem for p in MSGS])
def test_generated_class_has_the_fields(path):
    import importlib
    cls = getattr(importlib.import_module('wmm_msgs.msg'), path.stem)
    slots = cls.get_fields_and_field_types()
    assert set(slots) == {name for _, name, _ in _fields(path)}
