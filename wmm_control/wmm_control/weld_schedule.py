"""Weld schedules: the timing, speeds and tolerances of one weld cycle (ROS-free).

One source of truth, in the house style of :mod:`wmm_control.params`: every field of
:class:`WeldSchedule` carries its description, unit and range; :data:`SCHEDULE_SPECS` is the flat
table the README's schedule table is generated from (``python -m wmm_control.docgen README.md``), and
``config/weld_schedules.yaml`` is generated from the built-in :data:`SCHEDULES`::

    python -m wmm_control.weld_schedule --write-config wmm_control/config/weld_schedules.yaml

An operator's schedule file has the same shape (``schedules: {name: {key: value}}``); a schedule lists
only what it changes from ``default`` (the built-in values when the file has no ``default``). Loading
validates everything; a bad file or value raises :class:`ScheduleError`, one line naming the file, the
schedule and the key. ``python -m wmm_control.weld_schedule FILE`` validates a file (exit 0 / 1).

The phases the values belong to (weld_cycle.py):
``idle -> checks -> acquire -> pre_flow -> arc_start -> travel -> ramp_down -> crater_fill -> post_flow -> done``.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Mapping, Optional

MM = 1e-3
DEG = math.pi / 180.0
DEFAULT_NAME = 'default'


def _f(default: float, description: str, unit: str, lo: float, hi: float):
    """A float dataclass field with the metadata the table and the validation read."""
    return field(default=float(default),
                 metadata={'description': description, 'unit': unit, 'min': float(lo), 'max': float(hi)})


@dataclass(frozen=True)
class WeldSchedule:
    """The values of one weld cycle, SI units (m, rad, s)."""

    name: str = DEFAULT_NAME
    # --- travel ---------------------------------------------------------------------------------
    travel_speed: float = _f(0.0, 'travel speed along the seam when the goal gives none '
                             '(0 = the control profile\'s v_R)', 'm/s', 0.0, 0.1)
    max_travel_speed: float = _f(0.02, 'largest travel speed a goal may ask for (faster goals are '
                                 'rejected)', 'm/s', 1e-4, 0.1)
    acceleration: float = _f(0.005, 'bound on dv_R/dt while travel ramps up (no step in v_R)',
                             'm/s^2', 1e-4, 1.0)
    deceleration: float = _f(0.02, 'bound on -dv_R/dt in ramp_down (also sets the braking distance '
                             'v^2 / 2a before the goal\'s length)', 'm/s^2', 1e-4, 1.0)
    stopped_speed: float = _f(0.5 * MM, 'measured travel speed below which the travel counts as '
                              'stopped (crater fill starts counting)', 'm/s', 1e-5, 0.01)
    travel_speed_tolerance: float = _f(0.5 * MM, 'torch speed along the seam at the goal\'s speed: '
                                       'p5..p95 of its 0.2 s means within the goal\'s speed +- this (the '
                                       'production target make sim measures)', 'm/s', 1e-5, 0.01)
    # --- gas and arc ----------------------------------------------------------------------------
    pre_flow_s: float = _f(0.5, 'shielding gas on before the arc is struck', 's', 0.0, 10.0)
    arc_establish_timeout_s: float = _f(1.0, 'arc_start: longest wait for the power source\'s '
                                        '"arc established" (then abort: arc off, gas post flow)',
                                        's', 0.05, 10.0)
    crater_fill_s: float = _f(0.5, 'arc on with the travel stopped at the end of the weld', 's',
                              0.0, 10.0)
    post_flow_s: float = _f(1.0, 'shielding gas on after the arc is off (also after an abort)', 's',
                            0.0, 30.0)
    # --- acquire --------------------------------------------------------------------------------
    acquire_tol_e2: float = _f(0.5 * MM, 'acquire: |e2| that counts as on the seam', 'm', 1e-5, 0.01)
    acquire_tol_e3: float = _f(1.0 * DEG, 'acquire: |e3| that counts as on the seam', 'rad', 1e-4, 0.5)
    acquire_dwell_s: float = _f(0.5, 'acquire: E_T must stay within the tolerance this long before '
                                'the arc may be struck', 's', 0.0, 10.0)
    travel_max_e2: float = _f(3.0 * MM, 'travel: |e2| above this aborts the weld (the torch is off '
                              'the seam)', 'm', 1e-4, 0.02)
    # --- per-phase timeouts ---------------------------------------------------------------------
    checks_timeout_s: float = _f(1.0, 'checks: longest wait for every check to pass once the goal '
                                 'is accepted', 's', 0.0, 10.0)
    acquire_timeout_s: float = _f(15.0, 'acquire: longest wait for E_T to settle within the '
                                  'tolerance for the dwell', 's', 0.1, 300.0)
    travel_timeout_s: float = _f(3600.0, 'travel: longest time at speed before the weld is aborted',
                                 's', 1.0, 86400.0)
    ramp_down_timeout_s: float = _f(10.0, 'ramp_down: longest time for v_R to reach zero', 's',
                                    0.1, 300.0)
    stop_timeout_s: float = _f(3.0, 'crater_fill: longest wait for the measured travel to stop',
                               's', 0.1, 60.0)


SCHEDULE_FIELDS = tuple(f for f in dataclasses.fields(WeldSchedule) if f.name != 'name')


@dataclass(frozen=True)
class ScheduleSpec:
    """Declaration data of one schedule value (the README table row)."""

    name: str
    description: str
    unit: str
    min: float
    max: float
    default: float


SCHEDULE_SPECS: Dict[str, ScheduleSpec] = {
    f.name: ScheduleSpec(f.name, f.metadata['description'], f.metadata['unit'], f.metadata['min'],
                         f.metadata['max'], float(f.default))
    for f in SCHEDULE_FIELDS}

# The built-in schedules (config/weld_schedules.yaml is generated from them).
SCHEDULES: Dict[str, WeldSchedule] = {
    DEFAULT_NAME: WeldSchedule(),
    # thin sheet: gentler start, longer crater fill, longer gas cover
    'thin_sheet': WeldSchedule(name='thin_sheet', acceleration=0.0025, pre_flow_s=0.8,
                               crater_fill_s=0.8, post_flow_s=2.0),
}


class ScheduleError(ValueError):
    """A bad schedule file or value; ``str()`` is one line naming the file, schedule and key."""

    def __init__(self, message: str, source: str = '', schedule: str = '', key: str = ''):
        where = ': '.join(p for p in (source, f'schedule {schedule!r}' if schedule else '',
                                      key) if p)
        super().__init__(f'{where}: {message}' if where else message)
        self.source, self.schedule, self.key = source, schedule, key


def check_value(key: str, value, source: str = '', schedule: str = '') -> float:
    """``value`` as a float if ``key`` is a schedule value and ``value`` a finite number in range."""
    spec = SCHEDULE_SPECS.get(key)
    if spec is None:
        raise ScheduleError(f'unknown key; valid: {", ".join(SCHEDULE_SPECS)}', source, schedule, key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScheduleError(f'{value!r} must be a number [{spec.unit}]', source, schedule, key)
    v = float(value)
    if not math.isfinite(v) or v < spec.min or v > spec.max:
        raise ScheduleError(f'{value!r} is out of range [{spec.min:g}, {spec.max:g}] {spec.unit} '
                            f'({spec.description})', source, schedule, key)
    return v


def validate_schedule(s: WeldSchedule, source: str = '') -> WeldSchedule:
    """``s`` if every value is in range and the values fit together; ScheduleError otherwise."""
    if not isinstance(s, WeldSchedule):
        raise ScheduleError(f'not a WeldSchedule: {s!r}', source)
    if not isinstance(s.name, str) or not s.name:
        raise ScheduleError(f'a schedule needs a non-empty name, got {s.name!r}', source)
    for f in SCHEDULE_FIELDS:
        check_value(f.name, getattr(s, f.name), source, s.name)
    if s.travel_speed > s.max_travel_speed:
        raise ScheduleError(f'{s.travel_speed:g} m/s is above max_travel_speed = '
                            f'{s.max_travel_speed:g} m/s', source, s.name, 'travel_speed')
    if s.max_travel_speed / s.deceleration > s.ramp_down_timeout_s:
        raise ScheduleError(f'{s.ramp_down_timeout_s:g} s is shorter than the ramp down from '
                            f'max_travel_speed at the deceleration '
                            f'({s.max_travel_speed / s.deceleration:g} s)', source, s.name,
                            'ramp_down_timeout_s')
    if s.acquire_dwell_s >= s.acquire_timeout_s:
        raise ScheduleError(f'{s.acquire_timeout_s:g} s leaves no time for the dwell of '
                            f'{s.acquire_dwell_s:g} s', source, s.name, 'acquire_timeout_s')
    return s


def schedule_from_mapping(name: str, values: Mapping, base: WeldSchedule = None,
                          source: str = '') -> WeldSchedule:
    """``base`` (default: the built-in default) with ``values`` applied, named ``name``; validated."""
    if not isinstance(name, str) or not name:
        raise ScheduleError(f'a schedule name must be a non-empty string, got {name!r}', source)
    if values is None:
        values = {}
    if not isinstance(values, Mapping):
        raise ScheduleError(f'must be a mapping of key: value, got {type(values).__name__}', source, name)
    changes = {}
    for key, value in values.items():
        changes[str(key)] = check_value(str(key), value, source, name)
    base = base or SCHEDULES[DEFAULT_NAME]
    return validate_schedule(dataclasses.replace(base, name=name, **changes), source)


def schedules_from_text(text: str, source: str = '<text>') -> Dict[str, WeldSchedule]:
    """Every schedule of a YAML text (``schedules: {name: {key: value}}``); ScheduleError if bad."""
    import yaml
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        line = ''
        mark = getattr(exc, 'problem_mark', None)
        if mark is not None:
            line = f' at line {mark.line + 1}'
        problem = getattr(exc, 'problem', None) or type(exc).__name__
        raise ScheduleError(f'not valid YAML{line}: {problem}', source) from None
    if not isinstance(data, Mapping) or set(data) != {'schedules'}:
        raise ScheduleError('expected one top-level key "schedules" (a mapping of schedule names)',
                            source)
    table = data['schedules']
    if not isinstance(table, Mapping) or not table:
        raise ScheduleError('"schedules" must be a non-empty mapping of schedule names', source)
    out: Dict[str, WeldSchedule] = {}
    default_values = table.get(DEFAULT_NAME)
    base = schedule_from_mapping(DEFAULT_NAME, default_values or {}, SCHEDULES[DEFAULT_NAME], source)
    out[DEFAULT_NAME] = base
    for name, values in table.items():
        if name == DEFAULT_NAME:
            continue
        out[str(name)] = schedule_from_mapping(str(name), values, base, source)
    return out


def load_schedules(path) -> Dict[str, WeldSchedule]:
    """Every schedule of the YAML file ``path`` (a ``default`` is always there); ScheduleError if bad."""
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ScheduleError(f'cannot read: {exc.strerror or exc}', str(p)) from None
    return schedules_from_text(text, str(p))


def select(schedules: Mapping[str, WeldSchedule], name: Optional[str]) -> WeldSchedule:
    """The schedule called ``name`` (empty/None = ``default``); ScheduleError listing the names."""
    key = name or DEFAULT_NAME
    if key not in schedules:
        raise ScheduleError(f'unknown weld schedule {key!r}; valid: {", ".join(sorted(schedules))}')
    return schedules[key]


def default_path() -> Path:
    """The installed config/weld_schedules.yaml (share/wmm_control/config), else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        p = Path(get_package_share_directory('wmm_control')) / 'config' / 'weld_schedules.yaml'
        if p.is_file():
            return p
    except Exception:   # no ament index (plain pytest): the source tree
        pass
    return Path(__file__).resolve().parents[1] / 'config' / 'weld_schedules.yaml'


# --- generated file -------------------------------------------------------------------------------
def _yaml_float(v: float) -> str:
    from wmm_control.params import _yaml_float as yf
    return yf(v)


def config_yaml(schedules: Mapping[str, WeldSchedule] = None) -> str:
    """The text of config/weld_schedules.yaml for ``schedules`` (default: the built-in ones); every
    schedule written out in full, each value with its unit."""
    schedules = SCHEDULES if schedules is None else schedules
    lines = ['# Weld schedules (issue 13). Generated by `python -m wmm_control.weld_schedule '
             '--write-config <file>` from weld_schedule.py.',
             '# SI units (m, rad, s). Ranges and meanings: the README\'s schedule table. An operator '
             'file may list only what a',
             '# schedule changes from `default`; check one with `python -m wmm_control.weld_schedule '
             'FILE`.',
             'schedules:']
    for name, s in schedules.items():
        lines.append(f'  {name}:')
        for f in SCHEDULE_FIELDS:
            spec = SCHEDULE_SPECS[f.name]
            lines.append(f'    {f.name}: {_yaml_float(getattr(s, f.name))}   # [{spec.unit}]')
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m wmm_control.weld_schedule',
                                 description='Validate a weld schedule file (exit 0 when valid).')
    ap.add_argument('file', nargs='?', help='the weld schedule YAML file to validate')
    ap.add_argument('--write-config', metavar='FILE', help='write the built-in schedules to FILE')
    a = ap.parse_args(argv)
    if a.write_config:
        Path(a.write_config).write_text(config_yaml())
        print(a.write_config)
    if a.file:
        try:
            schedules = load_schedules(a.file)
        except ScheduleError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 1
        print(f'{a.file}: {len(schedules)} valid weld schedule(s): {", ".join(schedules)}')
    if not (a.file or a.write_config):
        ap.print_usage(sys.stderr)
        return 2
    return 0


for _s in SCHEDULES.values():
    validate_schedule(_s, 'weld_schedule.SCHEDULES')
del _s

if __name__ == '__main__':
    sys.exit(main())
