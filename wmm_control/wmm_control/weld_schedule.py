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

The procedure (the welding procedure specification's electrical values): the ``process``, whose
thermal efficiency k (EN 1011-1 / ISO/TR 17671-1: :data:`THERMAL_EFFICIENCY`) enters the heat input
Q = k U I / v, the current and voltage setpoints sent to the power source with the weld command, and
the min/max windows of current, voltage, travel speed and heat input that the weld record
(:mod:`wmm_control.weld_record`) checks every millimetre against.

The phases the values belong to (weld_cycle.py):
``idle -> checks -> acquire -> pre_flow -> arc_start -> travel -> ramp_down -> crater_fill -> post_flow -> done``,
and ``arc_recovery`` (travel -> arc_recovery -> travel) for an arc lost in travel.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Mapping, Optional, Tuple

MM = 1e-3
DEG = math.pi / 180.0
DEFAULT_NAME = 'default'
# thermal efficiency k of the heat input Q = k U I / v by process (EN 1011-1 / ISO/TR 17671-1)
THERMAL_EFFICIENCY: Dict[str, float] = {'mig_mag': 0.8, 'tig': 0.6, 'saw': 1.0}
PROCESS_NAMES = {'mig_mag': 'MIG/MAG (gas metal arc)', 'tig': 'TIG (gas tungsten arc)',
                 'saw': 'submerged arc'}
# (min, max) window pairs: each min must be below its max
WINDOWS = (('current', 'A'), ('voltage', 'V'), ('travel_speed', 'm/s'), ('heat_input', 'kJ/mm'))


def _f(default: float, description: str, unit: str, lo: float, hi: float):
    """A float dataclass field with the metadata the table and the validation read."""
    return field(default=float(default),
                 metadata={'description': description, 'unit': unit, 'min': float(lo), 'max': float(hi)})


def _i(default: int, description: str, unit: str, lo: int, hi: int):
    """An integer dataclass field (a count): as :func:`_f`, the value must be a whole number."""
    return field(default=int(default), metadata={'description': description, 'unit': unit, 'min': float(lo),
                                                 'max': float(hi), 'integer': True})


@dataclass(frozen=True)
class WeldSchedule:
    """The values of one weld cycle, SI units (m, rad, s)."""

    name: str = DEFAULT_NAME
    # --- travel ---------------------------------------------------------------------------------
    travel_speed: float = _f(0.0, 'travel speed along the seam when the goal gives none '
                             '(0 = the control profile\'s v_R)', 'm/s', 0.0, 0.1)
    max_travel_speed: float = _f(0.02, 'largest travel speed a goal may ask for (faster goals are '
                                 'rejected)', 'm/s', 1e-4, 0.1)
    max_length: float = _f(100.0, 'longest weld a goal may ask for (longer goals are rejected; a goal\'s '
                           'length 0 welds to the seam\'s end)', 'm', 1e-3, 10000.0)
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
    arc_establish_timeout_s: float = _f(1.0, 'arc_start (and a re-strike in arc_recovery): longest wait '
                                        'for the power source\'s "arc established" (then abort: arc off, '
                                        'gas post flow; a re-strike strikes again while max_restarts allows)',
                                        's', 0.05, 10.0)
    crater_fill_s: float = _f(0.5, 'arc on with the travel stopped at the end of the weld', 's',
                              0.0, 10.0)
    post_flow_s: float = _f(1.0, 'shielding gas on after the arc is off (also after an abort, and after '
                            'the weld driver dropped the arc)', 's', 0.0, 30.0)
    max_standstill_s: float = _f(0.5, 'travel: longest the platform may stand still with the arc on before '
                                 'the weld driver drops the arc (capped by its own max_standstill_s)', 's',
                                 0.05, 10.0)
    # --- acquire --------------------------------------------------------------------------------
    acquire_tol_e2: float = _f(0.5 * MM, 'acquire: |e2| that counts as on the seam', 'm', 1e-5, 0.01)
    acquire_tol_e3: float = _f(1.0 * DEG, 'acquire: |e3| that counts as on the seam', 'rad', 1e-4, 0.5)
    acquire_dwell_s: float = _f(0.5, 'acquire: E_T must stay within the tolerance this long before '
                                'the arc may be struck', 's', 0.0, 10.0)
    travel_max_e2: float = _f(3.0 * MM, 'travel, arc_recovery: |e2| above this aborts the weld (the '
                              'torch is off the seam)', 'm', 1e-4, 0.02)
    # --- per-phase timeouts ---------------------------------------------------------------------
    checks_timeout_s: float = _f(1.0, 'checks: longest wait for every check to pass once the goal '
                                 'is accepted', 's', 0.0, 10.0)
    acquire_timeout_s: float = _f(15.0, 'acquire: longest wait for E_T to settle within the '
                                  'tolerance for the dwell', 's', 0.1, 300.0)
    travel_timeout_s: float = _f(3600.0, 'travel: longest time at speed before the weld is aborted',
                                 's', 1.0, 86400.0)
    ramp_down_timeout_s: float = _f(10.0, 'ramp_down: longest time for v_R to reach zero', 's',
                                    0.1, 300.0)
    stop_timeout_s: float = _f(3.0, 'crater_fill, arc_recovery: longest wait for the measured travel '
                               'to stop', 's', 0.1, 60.0)
    # --- arc restart (arc_recovery) -----------------------------------------------------------------
    max_restarts: int = _i(2, 'arc lost in travel: most re-strikes in one weld (each strike after a loss, '
                           'failed or not, counts; then abort); 0 = the first loss aborts the weld', 'count',
                           0, 10)
    restart_overlap: float = _f(10.0 * MM, 'arc lost in travel: the reference backs up this far behind the '
                                'point of the loss before the re-strike (this length is welded twice)', 'm',
                                0.0, 0.1)
    restart_backtrack_speed: float = _f(5.0 * MM, 'arc_recovery: speed of the reference backing up along '
                                        'the seam (v_R < 0, ramped with acceleration and deceleration)',
                                        'm/s', 1e-4, 0.1)
    # --- procedure (power source setpoints, windows the weld record checks) -----------------------
    process: str = field(default='mig_mag', metadata={
        'description': 'welding process, whose thermal efficiency k enters Q = k U I / v (EN 1011-1: '
                       'mig_mag 0.8, tig 0.6, saw 1.0)', 'unit': '-', 'choices': tuple(THERMAL_EFFICIENCY)})
    current_setpoint: float = _f(160.0, 'weld current the power source is set to (sent with the weld '
                                 'command)', 'A', 5.0, 1500.0)
    voltage_setpoint: float = _f(22.0, 'arc voltage the power source is set to (sent with the weld '
                                 'command)', 'V', 5.0, 60.0)
    current_min: float = _f(145.0, 'window: lowest weld current (read-back) in travel', 'A', 0.0, 1500.0)
    current_max: float = _f(175.0, 'window: highest weld current (read-back) in travel', 'A', 0.0, 1500.0)
    voltage_min: float = _f(20.5, 'window: lowest arc voltage (read-back) in travel', 'V', 0.0, 60.0)
    voltage_max: float = _f(23.5, 'window: highest arc voltage (read-back) in travel', 'V', 0.0, 60.0)
    travel_speed_min: float = _f(6.0 * MM, 'window: lowest travel speed of the torch along the seam in '
                                 'travel', 'm/s', 0.0, 0.1)
    travel_speed_max: float = _f(9.0 * MM, 'window: highest travel speed of the torch along the seam in '
                                 'travel', 'm/s', 0.0, 0.1)
    heat_input_min: float = _f(0.30, 'window: lowest heat input Q = k U I / v in travel', 'kJ/mm',
                               0.0, 20.0)
    heat_input_max: float = _f(0.45, 'window: highest heat input Q = k U I / v in travel', 'kJ/mm',
                               0.0, 20.0)

    @property
    def thermal_efficiency(self) -> float:
        """k of :attr:`process` (EN 1011-1)."""
        return THERMAL_EFFICIENCY[self.process]

    def window(self, quantity: str) -> Tuple[float, float]:
        """(min, max) of ``quantity`` (one of :data:`WINDOWS`' names)."""
        return getattr(self, f'{quantity}_min'), getattr(self, f'{quantity}_max')


SCHEDULE_FIELDS = tuple(f for f in dataclasses.fields(WeldSchedule) if f.name != 'name')
CHOICE_FIELDS = frozenset(f.name for f in SCHEDULE_FIELDS if 'choices' in f.metadata)


@dataclass(frozen=True)
class ScheduleSpec:
    """Declaration data of one schedule value (the README table row)."""

    name: str
    description: str
    unit: str
    min: float
    max: float
    default: object
    choices: Tuple[str, ...] = ()     # a named choice (min/max unused)
    integer: bool = False             # a count: a whole number


SCHEDULE_SPECS: Dict[str, ScheduleSpec] = {
    f.name: (ScheduleSpec(f.name, f.metadata['description'], f.metadata['unit'], math.nan, math.nan,
                          f.default, tuple(f.metadata['choices'])) if 'choices' in f.metadata else
             ScheduleSpec(f.name, f.metadata['description'], f.metadata['unit'], f.metadata['min'],
                          f.metadata['max'], float(f.default), (), bool(f.metadata.get('integer', False))))
    for f in SCHEDULE_FIELDS}

# The built-in schedules (config/weld_schedules.yaml is generated from them).
SCHEDULES: Dict[str, WeldSchedule] = {
    DEFAULT_NAME: WeldSchedule(),
    # thin sheet: gentler start, longer crater fill, longer gas cover
    'thin_sheet': WeldSchedule(name='thin_sheet', acceleration=0.0025, pre_flow_s=0.8,
                               crater_fill_s=0.8, post_flow_s=2.0, current_setpoint=120.0,
                               voltage_setpoint=19.0, current_min=110.0, current_max=130.0,
                               voltage_min=17.5, voltage_max=20.5, heat_input_min=0.18,
                               heat_input_max=0.30),
}


class ScheduleError(ValueError):
    """A bad schedule file or value; ``str()`` is one line naming the file, schedule and key."""

    def __init__(self, message: str, source: str = '', schedule: str = '', key: str = ''):
        where = ': '.join(p for p in (source, f'schedule {schedule!r}' if schedule else '',
                                      key) if p)
        super().__init__(f'{where}: {message}' if where else message)
        self.source, self.schedule, self.key = source, schedule, key


def check_value(key: str, value, source: str = '', schedule: str = ''):
    """``value`` as a float (an int for a count) if ``key`` is a schedule value and ``value`` a finite
    number in range (a whole number for a count; a choice key: one of its choices, as a str)."""
    spec = SCHEDULE_SPECS.get(key)
    if spec is None:
        raise ScheduleError(f'unknown key; valid: {", ".join(SCHEDULE_SPECS)}', source, schedule, key)
    if spec.choices:
        if not isinstance(value, str) or value not in spec.choices:
            raise ScheduleError(f'{value!r} is not one of {", ".join(spec.choices)} ({spec.description})',
                                source, schedule, key)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScheduleError(f'{value!r} must be a number [{spec.unit}]', source, schedule, key)
    v = float(value)
    if not math.isfinite(v) or v < spec.min or v > spec.max:
        raise ScheduleError(f'{value!r} is out of range [{spec.min:g}, {spec.max:g}] {spec.unit} '
                            f'({spec.description})', source, schedule, key)
    if spec.integer:
        if not v.is_integer():
            raise ScheduleError(f'{value!r} must be a whole number [{spec.unit}]', source, schedule, key)
        return int(v)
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
    if s.restart_backtrack_speed > s.max_travel_speed:
        raise ScheduleError(f'{s.restart_backtrack_speed:g} m/s is above max_travel_speed = '
                            f'{s.max_travel_speed:g} m/s', source, s.name, 'restart_backtrack_speed')
    if s.acquire_dwell_s >= s.acquire_timeout_s:
        raise ScheduleError(f'{s.acquire_timeout_s:g} s leaves no time for the dwell of '
                            f'{s.acquire_dwell_s:g} s', source, s.name, 'acquire_timeout_s')
    for q, unit in WINDOWS:
        lo, hi = s.window(q)
        if lo >= hi:
            raise ScheduleError(f'{lo:g} {unit} is not below {q}_max = {hi:g} {unit}', source, s.name,
                                f'{q}_min')
    for q, setpoint, unit in (('current', s.current_setpoint, 'A'), ('voltage', s.voltage_setpoint, 'V')):
        lo, hi = s.window(q)
        if not lo <= setpoint <= hi:
            raise ScheduleError(f'{setpoint:g} {unit} is outside its window [{lo:g}, {hi:g}] {unit}',
                                source, s.name, f'{q}_setpoint')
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
            v = getattr(s, f.name)
            text = v if spec.choices else str(int(v)) if spec.integer else _yaml_float(v)
            lines.append(f'    {f.name}: {text}   # [{"|".join(spec.choices) if spec.choices else spec.unit}]')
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
