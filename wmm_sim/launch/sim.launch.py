"""The WMM simulation graph: sim + manipulator/platform controllers (+ recorder, + drivers with hil).

    ros2 launch wmm_sim sim.launch.py seam:=straight_arc_1m duration:=60 profile:=production rate:=100 \
        sensors:=quantised realtime:=false bag:=/tmp/wmm_bag [composed:=false] [loop:=wait]

The nodes come from ``wmm_sim.graph.sim_graph`` (the same NodeSpecs ``make sim`` starts as processes),
turned into launch_ros actions by ``wmm_control.graph_spec.to_launch_node``; in lockstep by default as
ONE process (``composed_sim``, ``wmm_sim.composed``) that runs those nodes, each with its own name and
parameters (``composed:=false``: one process per node). ``make sim`` is the
supported way to run and report a weld; this file is for the robot PC / RViz users with a full ROS
install. Needs launch / launch_ros; on machines without them the file still imports, and
generate_launch_description() says what is missing.
"""
from wmm_control.graph_spec import launch_description
from wmm_sim.composed import DEFAULT_LOOP, USER_LOOPS
from wmm_sim.graph import MAIN_JOB_CYCLE

# (name, default, description): the options of make sim
ARGUMENTS = (
    ('seam', 'straight_arc_1m', 'seam of wmm_sim.seams'),
    ('duration', '60.0', 'weld duration [s]'),
    ('profile', 'production', 'controller profile: paper | production'),
    ('ic', 'table2', 'initial condition: table2 | text'),
    ('rate', '100.0', 'control rate [Hz], 50..1000'),
    ('sensors', 'quantised', 'sensor model: ideal | quantised | delayed'),
    ('disturbance', 'none', 'platform disturbance: none | constant | sinusoid | bounded_random'),
    ('seed', '0', 'seed of sensor noise and random disturbances'),
    ('realtime', 'false', 'true: wall-clock pacing, controllers on trigger timer; false: lockstep'),
    ('hil', 'false', 'true: the drivers talk to emulated boards on ptys (real time)'),
    ('hil_dir', '/tmp/wmm-hil', 'directory of the emulated boards\' pty symlinks'),
    ('bag', '', 'record a rosbag2 MCAP bag into this (new) directory; empty: no recorder'),
    ('exit_on_done', 'false', 'false: the simulated robot stays up, weld after weld (standing still in between), '
     'until the launch ends; true: the sim exits at the end of its weld (as make sim)'),
    ('namespace', '', "the simulated robot's namespace (empty: root); with one, /clock is /NAME/clock"),
    ('cycle', MAIN_JOB_CYCLE, 'weld: the weld supervisor in the graph (the Weld action /wmm/weld gates the run: '
     'the robot stands still until a goal; e.g. ros2 run wmm_control weld --length 0.3); none: the reference '
     'moves from t_0'),
    ('composed', 'true', 'lockstep: every node in one process (wmm_sim.composed, the default of make sim); '
     'false: one process per node. Real time and hil: always one process per node'),
    ('loop', DEFAULT_LOOP, 'composed: how its nodes talk to each other. bus: node to node in the process, DDS only '
     'for readers outside it (ros2 topic echo works); wait: every message through DDS (a publisher outside '
     'the process on the robot\'s own topics is heard)'),
)


def _true(text: str) -> bool:
    return text.strip().lower() in ('true', '1', 'yes', 'on')


def options_from(values: dict):
    """SimOptions from the launch arguments' string values (a ValueError names a bad one)."""
    from wmm_sim.graph import SimOptions
    try:
        return SimOptions(seam=values['seam'], duration_s=float(values['duration']), profile=values['profile'],
                          ic=values['ic'], control_rate_hz=float(values['rate']), sensors=values['sensors'],
                          disturbance=values['disturbance'], seed=int(values['seed']),
                          realtime=_true(values['realtime']), hil=_true(values['hil']),
                          hil_dir=values['hil_dir'], bag_dir=values['bag'] or None,
                          exit_on_done=_true(values['exit_on_done']), namespace=values['namespace'],
                          cycle=values['cycle'])
    except ValueError as exc:
        raise ValueError(f'sim.launch.py: bad argument: {exc}') from None


def specs_from(values: dict):
    """The NodeSpecs of the graph for the launch arguments' values (what ``make sim`` starts)."""
    from wmm_sim.composed import deploy
    from wmm_sim.graph import sim_graph
    options = options_from(values)
    loop = values.get('loop', DEFAULT_LOOP).strip()
    if loop not in USER_LOOPS:
        raise ValueError(f'sim.launch.py: bad argument: loop {loop!r}: one of {", ".join(USER_LOOPS)}')
    return deploy(sim_graph(options), composed=_true(values['composed']) and options.mode == 'lockstep', loop=loop)


def generate_launch_description():
    return launch_description(ARGUMENTS, specs_from, 'sim.launch.py')
