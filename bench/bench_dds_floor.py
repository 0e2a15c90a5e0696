#!/usr/bin/env python3
"""The DDS floor of one lockstep step: the message pattern of the sim graph with no work in it.

Three processes, as in ``make sim``: a "sim" that publishes one stamp's sensor set and waits (directly
on a wait set, as the sim node does) for both commands stamped the same, and two "controllers" (rclpy
EventsExecutor, as the controller nodes) that answer as soon as their inputs of that stamp are in,
without any maths. The real-time factor this reaches at 100 Hz is the ceiling of the whole graph on this
machine with rclpy and Fast DDS; the real graph (bench_graph.py) adds the plant, the sensors and the
controllers' maths and checks.

Patterns:
- ``contract``: the topics of a lockstep step (README topic table): TRACKING_ERROR, JOINT_STATES,
  WHEEL_ENCODERS and /clock out; ARM_JOINT_VELOCITY_CMD (to the sim and the platform controller),
  BASE_WHEEL_TORQUE_CMD and PLATFORM_MOTION (to the manipulator controller and the sim) back;
- ``minimal``: one message out to both, one back from each (the absolute floor of a 3-process round
  trip).

QoS: ``reliable`` (the contract's: reliable, keep last 10, volatile) or ``best_effort`` (the same with
best-effort reliability, what sensor streams often use: it saves Fast DDS's reliability bookkeeping, and
shows how far a QoS change of the contract would move the floor).

    scripts/localnet.sh python bench/bench_dds_floor.py --out /tmp/floor.json [--steps 3000]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

NS = 1_000_000_000
PREFIX = '/wmm_bench_floor'
LOOPS = ('events', 'single', 'waitset')
QOS = ('reliable', 'best_effort')


def _qos(name: str):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from wmm_control.topics import QOS_DEPTH
    return QoSProfile(depth=QOS_DEPTH, reliability=(ReliabilityPolicy.RELIABLE if name == 'reliable'
                                                    else ReliabilityPolicy.BEST_EFFORT))


def _topics():
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header
    from wmm_msgs.msg import JointVelocityCommand, PlatformMotion, TrackingError, WheelEncoders, WheelTorqueCommand
    from wmm_control import topics as T
    n = lambda t: PREFIX + t  # noqa: E731  (own names: never mixed up with a real graph)
    return {
        'contract': {
            'out': [(n(T.TRACKING_ERROR), TrackingError), (n(T.JOINT_STATES), JointState),
                    (n(T.WHEEL_ENCODERS), WheelEncoders), (n(T.CLOCK), Clock)],
            # role -> (inputs that complete a stamp, other subscriptions, outputs in publish order)
            'manip': ([n(T.TRACKING_ERROR), n(T.JOINT_STATES)], [(n(T.CLOCK), Clock),
                                                                 (n(T.PLATFORM_MOTION), PlatformMotion)],
                      [(n(T.ARM_JOINT_VELOCITY_CMD), JointVelocityCommand)]),
            'platform': ([n(T.TRACKING_ERROR), n(T.JOINT_STATES), n(T.WHEEL_ENCODERS)],
                         [(n(T.CLOCK), Clock), (n(T.ARM_JOINT_VELOCITY_CMD), JointVelocityCommand)],
                         [(n(T.BASE_WHEEL_TORQUE_CMD), WheelTorqueCommand), (n(T.PLATFORM_MOTION), PlatformMotion)]),
            'waits': [(n(T.ARM_JOINT_VELOCITY_CMD), JointVelocityCommand),
                      (n(T.BASE_WHEEL_TORQUE_CMD), WheelTorqueCommand)],
            'extra': [(n(T.PLATFORM_MOTION), PlatformMotion)],
        },
        'minimal': {
            'out': [(n('/ping'), Header)],
            'manip': ([n('/ping')], [], [(n('/pong_manip'), Header)]),
            'platform': ([n('/ping')], [], [(n('/pong_platform'), Header)]),
            'waits': [(n('/pong_manip'), Header), (n('/pong_platform'), Header)],
            'extra': [],
        },
    }


def _stamp_of(msg):
    h = getattr(msg, 'header', None)
    st = h.stamp if h is not None else (msg.clock if hasattr(msg, 'clock') else msg.stamp)
    return st.sec * NS + st.nanosec


def _set_stamp(msg, sec, nsec):
    h = getattr(msg, 'header', msg)
    st = h.clock if hasattr(h, 'clock') else h.stamp
    st.sec, st.nanosec = sec, nsec


def run_controller(pattern: str, role: str, loop: str, qos: str = 'reliable') -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    rclpy.init()
    node = rclpy.create_node(f'bench_floor_{role}')
    need, others, outs = _topics()[pattern][role]
    q = _qos(qos)
    pubs = [(node.create_publisher(cls, topic, q), cls()) for topic, cls in outs]
    for _, m in pubs:
        if hasattr(m, 'velocity') and not isinstance(m.velocity, float):
            m.velocity = [0.0, 0.0, 0.0]
    got = {}
    done = []

    def on_input(topic):
        def cb(msg):
            t = _stamp_of(msg)
            if t < 0 or (hasattr(msg, 'header') and msg.header.frame_id == 'stop'):
                done.append(1)
                return
            s = got.setdefault(t, set())
            s.add(topic)
            if len(s) == len(need):
                del got[t]
                for pub, m in pubs:
                    _set_stamp(m, t // NS, t % NS)
                    pub.publish(m)
        return cb

    subs = []
    for topic in need:
        cls = dict(_topics()[pattern]['out'])[topic]
        subs.append(node.create_subscription(cls, topic, on_input(topic), q))
    for topic, cls in others:
        subs.append(node.create_subscription(cls, topic, lambda m: None, q))
    if loop == 'waitset':             # no executor: a wait set over the subscriptions, callbacks called here
        from wmm_control.nodes.direct_wait import DirectWait
        waiter = DirectWait(node, subs)
        while not done and rclpy.ok():
            waiter.wait(0.2)
    else:
        ex = EventsExecutor() if loop == 'events' else SingleThreadedExecutor()
        ex.add_node(node)
        while not done and rclpy.ok():
            ex.spin_once(timeout_sec=0.2)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run_sim(pattern: str, steps: int, warmup: int, qos: str = 'reliable', pids=()) -> dict:
    import rclpy
    rclpy.init()
    node = rclpy.create_node('bench_floor_sim')
    p = _topics()[pattern]
    q = _qos(qos)
    pubs = [(node.create_publisher(cls, topic, q), cls()) for topic, cls in p['out']]
    for _, m in pubs:
        if hasattr(m, 'name'):
            m.name = ['joint_1', 'joint_2', 'joint_3']
            m.position = [0.1, 0.2, 0.3]
            m.velocity = [0.0, 0.0, 0.0]
    answered = {}                     # wait topic -> stamps answered

    def on_answer(topic):
        return lambda m: answered.setdefault(topic, set()).add(_stamp_of(m))
    subs = [node.create_subscription(cls, topic, on_answer(topic), q) for topic, cls in p['waits']]
    subs += [node.create_subscription(cls, topic, lambda m: None, q) for topic, cls in p['extra']]
    waits = [topic for topic, _ in p['waits']]
    deadline = time.monotonic() + 60
    want_subs = {'contract': [2, 2, 1, 2], 'minimal': [2]}[pattern]
    while time.monotonic() < deadline:
        if (all(pub.get_subscription_count() >= w for (pub, _), w in zip(pubs, want_subs))
                and all(s.get_publisher_count() >= 1 for s in subs)):
            break
        time.sleep(0.05)
    else:
        raise RuntimeError('the controller processes were not discovered within 60 s')
    from wmm_control.nodes.direct_wait import DirectWait
    waiter = DirectWait(node, subs)
    round_trips = []

    def step(k):
        t = (k + 1) * NS // 100
        for pub, m in pubs:
            _set_stamp(m, t // NS, t % NS)
        t0 = sent = time.perf_counter()
        for pub, m in pubs:
            pub.publish(m)
        while not all(t in answered.get(w, ()) for w in waits):
            waiter.wait(0.1 if k < warmup else 1.0)
            if k < warmup and time.perf_counter() - sent > 0.3:
                # a reader matched on one side only loses what came before (best effort always,
                # reliable volatile too): re-send the warm-up step, the controllers answer it again
                sent = time.perf_counter()
                for pub, m in pubs:
                    pub.publish(m)
            if time.perf_counter() - t0 > 5.0:
                raise RuntimeError(f'no answer for step {k} within 5 s')
        round_trips.append(time.perf_counter() - t0)
        answered.clear()

    for k in range(warmup):          # proves every link before timing (discovery is asymmetric)
        step(k)
    round_trips.clear()
    from bench_common import cpu_seconds
    procs = [os.getpid(), *pids]

    def cpu():
        vals = [cpu_seconds(p) for p in procs]
        return None if None in vals else sum(vals)
    cpu0 = cpu()
    t_start = time.perf_counter()
    for k in range(warmup, warmup + steps):
        step(k)
    wall = time.perf_counter() - t_start
    cpu1 = cpu()
    for pub, m in pubs:               # stop the controllers
        if hasattr(m, 'header'):
            m.header.frame_id = 'stop'
            pub.publish(m)
    time.sleep(0.2)
    node.destroy_node()
    rclpy.try_shutdown()
    round_trips.sort()
    cpu_s = None if cpu0 is None or cpu1 is None else cpu1 - cpu0
    return {'steps_per_s': steps / wall, 'rtf_at_100hz': steps / wall / 100.0, 'steps': steps,
            # CPU of the 3 processes over the timed steps: how busy the machine's cores were
            'cpu_ms_per_step': None if cpu_s is None else 1e3 * cpu_s / steps,
            'cpu_cores_busy': None if cpu_s is None else cpu_s / wall, 'cores': os.cpu_count(),
            'round_trip_p50_ms': 1e3 * round_trips[len(round_trips) // 2],
            'round_trip_p99_ms': 1e3 * round_trips[int(len(round_trips) * 0.99)]}


def measure(pattern: str, steps: int, loop: str = 'events', qos: str = 'reliable') -> dict:
    me = str(Path(__file__).resolve())
    procs = [subprocess.Popen([sys.executable, me, '--role', role, '--pattern', pattern, '--loop', loop,
                               '--qos', qos])
             for role in ('manip', 'platform')]
    try:
        return dict(run_sim(pattern, steps, warmup=20, qos=qos, pids=[pr.pid for pr in procs]), qos=qos)
    finally:
        for pr in procs:
            try:
                pr.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pr.kill()
                pr.wait()


# (result key, pattern, QoS): what bench_graph and this script's main measure
FLOOR_CASES = (('minimal', 'minimal', 'reliable'), ('contract', 'contract', 'reliable'),
               ('contract_best_effort', 'contract', 'best_effort'))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', help='JSON output path')
    ap.add_argument('--steps', type=int, default=3000)
    ap.add_argument('--role', choices=('manip', 'platform'), help=argparse.SUPPRESS)
    ap.add_argument('--pattern', choices=('contract', 'minimal'), default='contract', help=argparse.SUPPRESS)
    ap.add_argument('--loop', choices=LOOPS, default='events',
                    help="the controllers' loop: events (as the controller nodes), single, waitset (no executor)")
    ap.add_argument('--qos', choices=QOS, default='reliable',
                    help='reliability of every topic (the contract: reliable)')
    ap.add_argument('--compare-loops', action='store_true', help='measure the contract pattern with every loop')
    a = ap.parse_args(argv)
    if a.role:
        return run_controller(a.pattern, a.role, a.loop, a.qos)
    if not a.out:
        ap.error('--out is required')
    if 'ROS_DOMAIN_ID' not in os.environ or os.environ.get('WMM_IN_LOCALNET') is None:
        from wmm_sim.dds_isolation import apply_local_dds_env
        apply_local_dds_env()
    out = {}
    if a.compare_loops:
        for rep in range(2):
            for loop in LOOPS:
                r = measure('contract', a.steps, loop)
                out.setdefault(loop, []).append(r['rtf_at_100hz'])
                print(f'contract, controllers {loop:8s}: {r["rtf_at_100hz"]:5.2f}x', flush=True)
        Path(a.out).write_text(json.dumps(out, indent=2) + '\n')
        return 0
    for key, pattern, qos in FLOOR_CASES:
        r = out[key] = measure(pattern, a.steps, a.loop, qos if a.qos == 'reliable' else a.qos)
        print(f'DDS floor {key:20s}: {r["steps_per_s"]:7.0f} steps/s = {r["rtf_at_100hz"]:5.2f}x real time at '
              f'100 Hz, round trip p50 {r["round_trip_p50_ms"]:.3f} ms, CPU {r["cpu_ms_per_step"] or 0:.2f} ms per '
              f'step ({r["cpu_cores_busy"] or 0:.2f} of {r["cores"]} cores busy)', flush=True)
    out['notes'] = ('3 processes, no maths: the sim side waits on a wait set, the controllers use the '
                    'EventsExecutor; contract = the topics of one lockstep step, minimal = one message each way; '
                    'contract_best_effort = contract with best-effort reliability on every topic')
    Path(a.out).write_text(json.dumps(out, indent=2) + '\n')
    print(f'bench_dds_floor: {a.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
