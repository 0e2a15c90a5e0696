"""The simulation graph as :class:`~wmm_control.graph_spec.NodeSpec` s (ROS-free).

``run_sim`` (``make sim``) starts :func:`sim_graph` as processes; ``launch/sim.launch.py`` turns the
same list into launch_ros actions. Nodes:

- ``sim`` (wmm_sim, node ``wmm_sim``): plant + sensors, lockstep or real time;
- ``manipulator_controller`` / ``platform_controller`` (wmm_control, the profile's params file,
  ``use_sim_time``, ``trigger: synced`` in lockstep, ``timer`` in real time);
- ``recorder`` (wmm_sim, node ``wmm_recorder``) when a bag directory is given;
- ``--hil``: the sim drives the board emulators on pseudo-terminals (``wmm_sim.emulators``, embedded:
  they need the plant's state every period) and the four drivers of ``wmm_drivers`` talk to them and
  publish the sensor topics instead of the sim; the weld board (it needs no plant state) is emulated
  by the ``board_emulators`` node and the real ``weld_driver`` publishes the weld state; always real time.

- ``weld_supervisor`` (wmm_control) with ``cycle='weld'``: it serves the Weld action and gates the
  controllers (``require_cycle``); in lockstep it is a lockstep participant (``trigger: synced``) and the
  sim waits for its WeldCommand and CycleCommand stamped t_k (``weld_cycle``), holds at t_1 until a
  goal executes and ends when the cycle is done. ``cycle='none'``: the reference moves from t_0 as in
  the paper's simulation, the weld command and cycle topics are then external inputs
  (:data:`EXTERNAL_INPUTS`, like the operator's e-stop).

The publish/subscribe tables below (:data:`PUBLISHES`, :func:`subscriptions`) are what the sim waits
for before t_0 (so no message of the run is lost to discovery) and what the graph tests check against
the topic contract (:func:`check_graph`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Dict, List, Optional, Sequence, Tuple

from wmm_control import topics as T
from wmm_control.graph_spec import NodeSpec, in_namespace
from wmm_sim.scenario import Scenario

PACKAGE = 'wmm_sim'
SIM_SENSOR_TOPICS = (T.TOUCH_SENSOR_RAW, T.TRACKING_ERROR, T.JOINT_STATES, T.WHEEL_ENCODERS, T.ODOM)
SIM_ONLY_TOPICS = (T.CLOCK, T.SIM_GROUND_TRUTH, T.SIM_TRUE_TRACKING_ERROR, T.SIM_MARKERS)
# contract topics whose publisher may be outside the graph (the operator's e-stop; the weld command
# until the weld supervisor joins the graph): not having one is not a problem of the graph
EXTERNAL_INPUTS = (T.ESTOP, T.SHOP_ESTOP)          # published outside the graph (the operator, the shop)
CYCLE_INPUTS = (T.WELD_COMMAND, T.CYCLE, T.WELD_RECORD)   # the weld supervisor's: external in a graph without it
CYCLES = ('weld', 'none')
# the main job's cycle (make sim, sim.launch.py): it welds through the action; SimOptions' own default
# stays 'none' (the paper's simulation, the reference moving from t_0), which the graph tests compare
# sample for sample with the in-process loop
MAIN_JOB_CYCLE = 'weld'
BOARD_EMULATORS = 'board_emulators'
# --hil runs eleven Python processes on the 2-core CI machine: a sensor stream pausing 0.1-0.2 s
# there is load, not a fault (measured: the controllers' input_timeout_s 0.1 latched a safe stop in
# the travel of a --hil weld, ages 0.10-0.15 s). The robot keeps 0.1 s (robot.yaml). bench_hil: a
# 100 Hz --hil weld needs ~164 % of the two cores (189 % before the supervisor and the recorder drained
# their inputs directly), a 50 Hz one ~99 %; the suite's --hil weld runs at 50 Hz.
HIL_INPUT_TIMEOUT_S = 0.3
# The arc interlock's stream timeout (the weld driver's stream_timeout_s, 0.02 s on the robot: two control
# periods) for the simulated weld board in real time: the sim, both controllers and the supervisor are
# Python processes sharing this machine's cores with the test suite, and a stream pausing a few periods
# is load there, not a dead supervisor. Lockstep judges on sim time and keeps the robot's value; --hil
# gives the real weld driver HIL_INPUT_TIMEOUT_S like every other input. bench_arc_interlock measures
# the robot's value on the real-time graph.
REALTIME_ARC_STREAM_TIMEOUT_S = 0.05

# executable -> topics it publishes (every node also publishes /diagnostics)
PUBLISHES: Dict[str, Tuple[str, ...]] = {
    'sim': SIM_SENSOR_TOPICS + SIM_ONLY_TOPICS + (T.WELD_STATE, T.DIAGNOSTICS),
    'sim_hil': SIM_ONLY_TOPICS + (T.DIAGNOSTICS,),
    T.MANIPULATOR_CONTROLLER: (T.ARM_JOINT_VELOCITY_CMD, T.DIAGNOSTICS),
    T.PLATFORM_CONTROLLER: (T.BASE_WHEEL_TORQUE_CMD, T.PLATFORM_MOTION, T.PLATFORM_ERROR, T.DIAGNOSTICS),
    'recorder': (T.DIAGNOSTICS,),
    T.TOUCH_SENSOR_DRIVER: (T.TOUCH_SENSOR_RAW, T.TRACKING_ERROR, T.DIAGNOSTICS),
    T.JOINT_SENSOR_DRIVER: (T.JOINT_STATES, T.DIAGNOSTICS),
    T.BASE_DRIVER: (T.WHEEL_ENCODERS, T.ODOM, T.DIAGNOSTICS),
    T.ARM_DRIVER: (T.DIAGNOSTICS,),
    T.WELD_DRIVER: (T.WELD_STATE, T.DIAGNOSTICS),
    BOARD_EMULATORS: (T.DIAGNOSTICS,),
    T.WELD_SUPERVISOR: (T.CYCLE, T.WELD_COMMAND, T.WELD_RECORD, T.DIAGNOSTICS),
}
# executable -> topics it subscribes to (controllers: their inputs of doc/ARCHITECTURE.md)
SUBSCRIBES: Dict[str, Tuple[str, ...]] = {
    T.MANIPULATOR_CONTROLLER: (T.TRACKING_ERROR, T.JOINT_STATES, T.PLATFORM_MOTION, T.ESTOP, T.SHOP_ESTOP, T.CYCLE),
    T.PLATFORM_CONTROLLER: (T.JOINT_STATES, T.WHEEL_ENCODERS, T.TRACKING_ERROR, T.ARM_JOINT_VELOCITY_CMD,
                            T.ESTOP, T.SHOP_ESTOP, T.CYCLE),
    # weld command and platform motion: the weld board and its arc interlock, not in the step
    'sim': (T.ARM_JOINT_VELOCITY_CMD, T.BASE_WHEEL_TORQUE_CMD, T.WELD_COMMAND, T.CYCLE, T.PLATFORM_MOTION,
            T.ESTOP, T.SHOP_ESTOP),
    'sim_hil': (T.ARM_JOINT_VELOCITY_CMD, T.BASE_WHEEL_TORQUE_CMD),   # latency statistics only
    T.BASE_DRIVER: (T.BASE_WHEEL_TORQUE_CMD,),
    T.ARM_DRIVER: (T.ARM_JOINT_VELOCITY_CMD,),
    # the arc interlock watches the cycle, both controllers' commands and the platform's motion too
    T.WELD_DRIVER: (T.WELD_COMMAND, T.CYCLE, T.ARM_JOINT_VELOCITY_CMD, T.BASE_WHEEL_TORQUE_CMD, T.PLATFORM_MOTION,
                    T.ESTOP, T.SHOP_ESTOP),
    T.WELD_SUPERVISOR: (T.TRACKING_ERROR, T.TOUCH_SENSOR_RAW, T.JOINT_STATES, T.WHEEL_ENCODERS, T.ESTOP, T.SHOP_ESTOP,
                        T.ARM_JOINT_VELOCITY_CMD, T.BASE_WHEEL_TORQUE_CMD, T.PLATFORM_MOTION, T.WELD_STATE),
}
SERIES_SUBSCRIPTIONS = (T.PLATFORM_ERROR, T.PLATFORM_MOTION)   # the sim's, when it records the series
# what the recorder records by default (wmm_sim.nodes.recorder.DEFAULT_TOPICS derives from it, relative)
RECORDED_TOPICS = tuple(dict.fromkeys([t.name for t in T.TOPICS if t.name.startswith('/wmm/')]
                                      + [T.DIAGNOSTICS, T.CLOCK]))


@dataclass(frozen=True)
class SimOptions:
    """What ``make sim`` / ``sim.launch.py`` let the user choose (the scenario fields + how to run)."""

    # the scenario's defaults are Scenario's (one source of truth)
    seam: str = Scenario.seam
    duration_s: float = Scenario.duration_s
    profile: str = Scenario.profile
    ic: str = Scenario.ic
    control_rate_hz: float = Scenario.control_rate_hz
    sensors: str = Scenario.sensors
    disturbance: str = Scenario.disturbance
    seed: int = Scenario.seed
    realtime: bool = False
    hil: bool = False
    bag_dir: Optional[str] = None        # record a bag here (None: no recorder)
    series_path: str = ''                # the sim writes the series (.npz) here at the end
    stats_path: str = ''                 # ... and its run statistics (JSON)
    hil_dir: str = '/tmp/wmm-hil'        # pty symlinks of the emulated boards (--hil)
    executor: str = 'single'             # rclpy executor of the sim node (events | single)
    controller_executor: Optional[str] = None   # of the controllers (None: their default)
    exit_on_done: bool = True
    namespace: str = ''                  # the simulated robot's namespace ('' = root)
    cycle: str = 'none'                  # 'weld': the weld supervisor gates the run (CYCLES)
    board_faults: Tuple[str, ...] = ()   # weld-board faults along the seam (wmm_sim.board_faults)
    records_dir: str = ''                # the weld supervisor writes its weld records here
    weld_inject: str = ''                # the sim's weld_inject at start, e.g. 'arc_drop@0.15' ('' = none)

    @property
    def mode(self) -> str:
        return 'realtime' if (self.realtime or self.hil) else 'lockstep'

    def scenario_parameters(self) -> Dict[str, object]:
        return {'seam': self.seam, 'duration_s': float(self.duration_s), 'profile': self.profile,
                'ic': self.ic, 'control_rate_hz': float(self.control_rate_hz), 'sensors': self.sensors,
                'disturbance': self.disturbance, 'seed': int(self.seed)}


def hil_paths(hil_dir: str) -> Dict[str, str]:
    """Pty symlink of each emulated board interface (the drivers' ``port`` parameters)."""
    return {'touch': f'{hil_dir}/touch', 'arm_joints': f'{hil_dir}/arm_joints',
            'arm_motors': f'{hil_dir}/arm_motors', 'base': f'{hil_dir}/base', 'weld': f'{hil_dir}/weld'}


def _role(spec: NodeSpec) -> str:
    if spec.package == PACKAGE and spec.executable == 'sim':
        return 'sim_hil' if spec.parameters.get('hil') else 'sim'
    return spec.executable


def publications(spec: NodeSpec) -> Tuple[str, ...]:
    return PUBLISHES.get(_role(spec), (T.DIAGNOSTICS,))


def subscriptions(spec: NodeSpec, graph: Sequence[NodeSpec] = ()) -> Tuple[str, ...]:
    """Topics ``spec`` subscribes to; the recorder takes every recorded topic that has a publisher in
    ``graph``; nodes with use_sim_time also subscribe to /clock."""
    role = _role(spec)
    if role == 'recorder':
        published = {t for s in graph for t in publications(s)}
        subs = tuple(t for t in RECORDED_TOPICS if t in published)
    else:
        subs = SUBSCRIBES.get(role, ())
        if role in ('sim', 'sim_hil') and spec.parameters.get('series_path'):
            subs = tuple(dict.fromkeys(subs + SERIES_SUBSCRIPTIONS))
        if role in ('sim', 'sim_hil') and spec.parameters.get('weld_cycle'):
            subs = tuple(dict.fromkeys(subs + (T.CYCLE,) + ((T.WELD_STATE,) if role == 'sim_hil' else ())))
    if spec.parameters.get('use_sim_time') and T.CLOCK not in subs:
        subs = subs + (T.CLOCK,)
    return subs


def _counts(graph: Sequence[NodeSpec], exclude: NodeSpec) -> Tuple[Dict[str, int], Dict[str, int]]:
    """(subscribers, publishers) per topic of every node in ``graph`` except ``exclude``."""
    subs: Dict[str, int] = {}
    pubs: Dict[str, int] = {}
    for s in graph:
        if s is exclude:
            continue
        for t in subscriptions(s, graph):
            subs[t] = subs.get(t, 0) + 1
        for t in publications(s):
            pubs[t] = pubs.get(t, 0) + 1
    return subs, pubs


def _controller_specs(o: SimOptions) -> List[NodeSpec]:
    from wmm_control.nodes.specs import controller_specs
    extra = {'executor': o.controller_executor} if o.controller_executor else {}
    if o.cycle == 'weld':
        extra['require_cycle'] = True
    if o.hil:
        extra['input_timeout_s'] = HIL_INPUT_TIMEOUT_S
    return controller_specs(profile=o.profile, trigger='timer' if o.mode == 'realtime' else 'synced',
                            use_sim_time=True, control_rate_hz=float(o.control_rate_hz),
                            extra_parameters=extra or None)


def seam_length_from_start(o: SimOptions) -> float:
    """[m] from the touch sensor's contact point at t_0 to the end of the seam of ``o``."""
    from wmm_sim.sim_core import SimCore
    core = SimCore(Scenario(**o.scenario_parameters()), record=False)
    core.sample()
    return float(core.seam.length - core.sensors.last_contact.s)


def _supervisor_spec(o: SimOptions) -> NodeSpec:
    from wmm_control.nodes.specs import weld_supervisor_spec
    # the distance from the weld's start to the seam's end is known in simulation (the seam-end rule
    # uses it): the seam's length minus the arc length of the touch sensor's contact point at t_0
    # (the initial condition puts the robot some way along the seam)
    length = seam_length_from_start(o)
    extra: Dict[str, object] = {'trigger': 'synced' if o.mode == 'lockstep' else 'sample'}
    if o.records_dir:
        extra['records_dir'] = str(o.records_dir)
    if o.hil:
        extra.update(sensor_timeout_s=HIL_INPUT_TIMEOUT_S, command_timeout_s=HIL_INPUT_TIMEOUT_S,
                     weld_state_timeout_s=HIL_INPUT_TIMEOUT_S)
    return weld_supervisor_spec(profile=o.profile, use_sim_time=True, seam_length=length, extra_parameters=extra)


def _driver_specs(o: SimOptions) -> List[NodeSpec]:
    from wmm_drivers.robot_graph import driver_specs
    ports = hil_paths(o.hil_dir)
    port_of = {T.TOUCH_SENSOR_DRIVER: ports['touch'], T.JOINT_SENSOR_DRIVER: ports['arm_joints'],
               T.BASE_DRIVER: ports['base'], T.ARM_DRIVER: ports['arm_motors'], T.WELD_DRIVER: ports['weld']}
    from wmm_sim.scenario import Scenario
    from wmm_sim.sensors import touch_calibration
    # the touch driver is calibrated for the scenario's roller radius (Eq. 48), as the sim's sensor is
    cal = touch_calibration(Scenario(**o.scenario_parameters()).roller_radius)
    touch = {'calibration.roller_radius': cal.roller_radius, 'calibration.linear_offset': cal.linear_offset,
             'calibration.linear_range': list(cal.linear_range)}
    out = []
    for s in driver_specs(profile=o.profile, autostart=True):
        params = dict(s.parameters, port=port_of[s.name], use_sim_time=True)
        if s.name == T.TOUCH_SENSOR_DRIVER:
            params.update(touch)
        if s.name == T.WELD_DRIVER:
            params['stream_timeout_s'] = HIL_INPUT_TIMEOUT_S
        out.append(replace(s, parameters=params))
    return out


def sim_graph(options: SimOptions = SimOptions()) -> List[NodeSpec]:
    """The node list of one simulation run (sim first; see the module docstring)."""
    o = options
    if o.cycle not in CYCLES:
        raise ValueError(f'cycle must be one of {CYCLES}, got {o.cycle!r}')
    sim_params: Dict[str, object] = dict(o.scenario_parameters(), mode=o.mode, hil=bool(o.hil),
                                         hil_dir=o.hil_dir, exit_on_done=bool(o.exit_on_done),
                                         weld_cycle=o.cycle == 'weld')
    if o.mode == 'realtime' and not o.hil:
        sim_params['arc_stream_timeout_s'] = REALTIME_ARC_STREAM_TIMEOUT_S
    # '' cannot be written as '-p name:=' on a command line: unset paths stay at the node's default ('')
    sim_params.update({k: v for k, v in (('series_path', o.series_path), ('stats_path', o.stats_path),
                                         ('weld_inject', o.weld_inject)) if v})
    if o.board_faults:
        sim_params['board_faults'] = ','.join(o.board_faults)
    sim = NodeSpec(PACKAGE, 'sim', T.SIM, parameters=sim_params, arguments=('--executor', o.executor))
    graph: List[NodeSpec] = [sim, *_controller_specs(o)]
    if o.cycle == 'weld':
        graph.append(_supervisor_spec(o))
    if o.hil:
        graph += _driver_specs(o)
        # the weld board needs no plant state: the standalone emulator node hosts it (only it)
        graph.append(NodeSpec(PACKAGE, 'board_emulators', BOARD_EMULATORS,
                              parameters={'boards': ['weld'], 'weld_path': hil_paths(o.hil_dir)['weld']}))
    if o.bag_dir:
        graph.append(NodeSpec(PACKAGE, 'recorder', T.RECORDER, parameters={'output': str(o.bag_dir)},
                              required=False))
    # what the sim waits for before t_0: every subscriber of what it publishes, the commands' publishers
    subs, pubs = _counts(graph, sim)
    mine = publications(sim)
    expect_subs = [f'{t}={subs[t]}' for t in mine if t != T.DIAGNOSTICS and subs.get(t)]
    wanted_pubs = [T.ARM_JOINT_VELOCITY_CMD, T.BASE_WHEEL_TORQUE_CMD, T.PLATFORM_MOTION, T.CYCLE, T.WELD_COMMAND]
    # inter-controller feedback must be matched too (a lost t_0 feedback breaks determinism)
    for t in (T.ARM_JOINT_VELOCITY_CMD, T.PLATFORM_MOTION):
        n = subs.get(t, 0) + (1 if t in subscriptions(sim) else 0)
        expect_subs.append(f'{t}={n}')
    expect_pubs = [f'{t}={pubs[t]}' for t in wanted_pubs if pubs.get(t)]
    sim_params.update(expect_subscribers=expect_subs, expect_publishers=expect_pubs)
    graph[0] = replace(sim, parameters=sim_params)
    # several simulated robots in one domain: each graph under its namespace, with its own clock
    return in_namespace(graph, o.namespace, T.sim_clock_remap(o.namespace))


def graph_topics(graph: Sequence[NodeSpec]) -> Dict[str, str]:
    """topic -> contract type of every contract topic published in ``graph``."""
    out = {}
    for s in graph:
        for t in publications(s):
            if t in T.TOPIC_BY_NAME:
                out[t] = T.TOPIC_BY_NAME[t].type
    return out


def check_graph(graph: Sequence[NodeSpec]) -> List[str]:
    """Problems of a graph against the topic contract (empty list: consistent):
    every contract topic (except the operator's e-stop) has exactly its contract publisher(s) in the
    graph, every subscribed contract topic has a publisher, node names are unique."""
    problems = []
    names = [s.name for s in graph]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        problems.append(f'duplicate node names {dup}')
    published: Dict[str, List[str]] = {}
    for s in graph:
        for t in publications(s):
            published.setdefault(t, []).append(s.name)
    for topic in T.TOPICS:
        who = published.get(topic.name, [])
        if not who and (topic.name in EXTERNAL_INPUTS or topic.name in CYCLE_INPUTS):
            continue
        if not who:
            problems.append(f'{topic.name} has no publisher in the graph (contract: {topic.publisher})')
        elif topic.name != T.DIAGNOSTICS:
            if len(who) > 1:
                problems.append(f'{topic.name} has {len(who)} publishers {who}')
            elif who[0] not in topic.publisher and topic.publisher != 'every node':
                problems.append(f'{topic.name} is published by {who[0]}, contract says {topic.publisher}')
    for s in graph:
        for t in subscriptions(s, graph):
            if t in T.TOPIC_BY_NAME and t not in EXTERNAL_INPUTS + CYCLE_INPUTS and t not in published:
                problems.append(f'{s.name} subscribes to {t}, which nothing in the graph publishes')
    return problems


__all__ = ['SimOptions', 'sim_graph', 'graph_topics', 'check_graph', 'publications', 'subscriptions',
           'hil_paths', 'PUBLISHES', 'SUBSCRIBES', 'EXTERNAL_INPUTS', 'CYCLE_INPUTS', 'CYCLES', 'MAIN_JOB_CYCLE']
