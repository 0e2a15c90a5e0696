"""Synthetic WMM graph for the bag tests: a publisher process and message factories.

``python bag_synth.py publish --count N [--late-topic]`` publishes N messages on each of the synthetic
topics (header stamps t_k = k * 10 ms, sim time on /clock), after every topic has a matched subscriber,
then prints ``published <topic> <n>`` per topic and keeps running until SIGINT. With ``--late-topic``
a further topic appears only after the first batch (late discovery).
"""
from __future__ import annotations

import argparse
import sys
import time

from wmm_control import topics as T


STEP_NS = 10_000_000
# topic -> type of the synthetic graph (a mix of wmm_msgs and standard types, plus /clock)
SYNTH = {
    T.TRACKING_ERROR: 'wmm_msgs/msg/TrackingError',
    T.JOINT_STATES: 'sensor_msgs/msg/JointState',
    T.WHEEL_ENCODERS: 'wmm_msgs/msg/WheelEncoders',
    T.ARM_JOINT_VELOCITY_CMD: 'wmm_msgs/msg/JointVelocityCommand',
    T.BASE_WHEEL_TORQUE_CMD: 'wmm_msgs/msg/WheelTorqueCommand',
    T.CLOCK: 'rosgraph_msgs/msg/Clock',
}
LATE = (T.PLATFORM_ERROR, 'wmm_msgs/msg/PlatformError')


def make_message(topic: str, k: int):
    """The k-th synthetic message of ``topic``: stamp t_k and fields that encode k (checkable)."""
    from builtin_interfaces.msg import Time
    type_name = SYNTH.get(topic) or LATE[1]
    msg = T.message_class(type_name)()
    ns = (k + 1) * STEP_NS
    stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    if type_name == 'rosgraph_msgs/msg/Clock':
        msg.clock = stamp
        return msg
    msg.header.stamp = stamp
    if type_name == 'wmm_msgs/msg/TrackingError':
        msg.e1, msg.e2, msg.e3, msg.valid = 1e-3 * k, -2e-3 * k, 1e-4 * k, True
    elif type_name == 'sensor_msgs/msg/JointState':
        msg.name = list(T.JOINT_NAMES)
        msg.position = [0.1 * k, 0.2, 0.3]
        msg.velocity = [0.0, 0.0, float(k)]
    elif type_name == 'wmm_msgs/msg/WheelEncoders':
        msg.sequence, msg.right_ticks, msg.left_ticks, msg.ticks_per_rev, msg.valid = k, 3 * k, -k, 4096, True
    elif type_name == 'wmm_msgs/msg/JointVelocityCommand':
        msg.velocity = [float(k), 0.5, -0.5]
    elif type_name == 'wmm_msgs/msg/WheelTorqueCommand':
        msg.right_torque, msg.left_torque = 0.01 * k, -0.01 * k
    elif type_name == 'wmm_msgs/msg/PlatformError':
        msg.e4, msg.s1 = 1e-3 * k, float(k)
    return msg


def index_of(topic: str, msg) -> int:
    """Inverse of :func:`make_message`: k from the stamp."""
    stamp = msg.clock if topic == T.CLOCK else msg.header.stamp
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) // STEP_NS - 1


def _publish(args) -> int:
    import rclpy
    from rclpy.qos import QoSProfile
    rclpy.init()
    node = rclpy.create_node('wmm_bag_synth')
    qos = QoSProfile(depth=T.QOS_DEPTH)
    chosen = {t: ty for t, ty in SYNTH.items() if not args.topics or t in args.topics}
    pubs = {t: node.create_publisher(T.message_class(ty), t, qos) for t, ty in chosen.items()}

    def wait_matched(ps):
        end = time.monotonic() + 30
        while any(p.get_subscription_count() < args.subscribers for p in ps):
            if time.monotonic() > end:
                short = sorted(p.topic_name for p in ps if p.get_subscription_count() < args.subscribers)
                sys.exit(f'bag_synth: fewer than {args.subscribers} subscriber(s) after 30 s on {short}')
            rclpy.spin_once(node, timeout_sec=0.02)

    def batch(ps, n):
        period = 1.0 / args.rate if args.rate > 0 else 0.0
        t0 = time.monotonic()
        for k in range(n):
            for topic, pub in ps.items():
                pub.publish(make_message(topic, k))
            if period:
                delay = t0 + (k + 1) * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
        for topic in ps:
            print(f'published {topic} {n}', flush=True)

    wait_matched(pubs.values())
    batch(pubs, args.count)
    if args.late_topic:
        late = {LATE[0]: node.create_publisher(T.message_class(LATE[1]), LATE[0], qos)}
        wait_matched(late.values())
        batch(late, args.count)
    print('synth done', flush=True)
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, Exception):
        pass
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('mode', choices=['publish'])
    ap.add_argument('--count', type=int, default=50)
    ap.add_argument('--rate', type=float, default=200.0, help='batches per second (0: as fast as possible)')
    ap.add_argument('--subscribers', type=int, default=1, help='matched subscriptions to wait for per topic')
    ap.add_argument('--late-topic', action='store_true')
    ap.add_argument('--topics', nargs='*', default=None, help='publish only these of the synthetic topics')
    sys.exit(_publish(ap.parse_args()))


def write_synthetic_bag(path, n: int = 50, topics=None, base_ns: int = 1_700_000_000_000_000_000,
                        with_clock: bool = True, custom_data=None, chunk_size: int = 4096):
    """A bag as the recorder would write it from the synthetic graph: message k of every topic has
    stamp t_k and log time base + t_k (+ a per-topic microsecond so the order is defined)."""
    from rclpy.serialization import serialize_message
    from wmm_sim.bag import BagWriter, default_qos_dict
    chosen = [t for t in (topics or SYNTH) if t != T.CLOCK]
    if with_clock:
        chosen = [T.CLOCK] + chosen
    with BagWriter(path, custom_data=custom_data, chunk_size=chunk_size) as w:  # many chunks
        for t in chosen:
            w.add_topic(t, SYNTH.get(t) or LATE[1], [default_qos_dict()])
        for k in range(n):
            for j, t in enumerate(chosen):
                w.write(t, base_ns + (k + 1) * STEP_NS + j * 1000, serialize_message(make_message(t, k)))
    return path


def bag_from_series(series, path, t0_ns: int = 0, profile: str = 'production'):
    """A bag as the lockstep sim graph records it, from a closed-loop series: per step k every topic
    stamped t_k (sensors, commands, platform error, ground truth), log time = stamp."""
    import math
    from rclpy.serialization import serialize_message
    from wmm_sim.bag import BagWriter, default_qos_dict
    types = {T.CLOCK: 'rosgraph_msgs/msg/Clock', T.TRACKING_ERROR: 'wmm_msgs/msg/TrackingError',
             T.SIM_TRUE_TRACKING_ERROR: 'wmm_msgs/msg/TrackingError', T.JOINT_STATES: 'sensor_msgs/msg/JointState',
             T.WHEEL_ENCODERS: 'wmm_msgs/msg/WheelEncoders', T.SIM_GROUND_TRUTH: 'nav_msgs/msg/Odometry',
             T.ARM_JOINT_VELOCITY_CMD: 'wmm_msgs/msg/JointVelocityCommand',
             T.BASE_WHEEL_TORQUE_CMD: 'wmm_msgs/msg/WheelTorqueCommand',
             T.PLATFORM_MOTION: 'wmm_msgs/msg/PlatformMotion', T.PLATFORM_ERROR: 'wmm_msgs/msg/PlatformError'}
    s = series
    with BagWriter(path, custom_data={'wmm.profile': profile}) as w:
        for topic, ty in types.items():
            w.add_topic(topic, ty, [default_qos_dict()])
        for k in range(len(s['t'])):
            ns = t0_ns + int(round(s['t'][k] * 1e9))
            msgs = {}
            for topic, ty in types.items():
                msg = T.message_class(ty)()
                stamp = msg.clock if topic == T.CLOCK else msg.header.stamp
                stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)
                msgs[topic] = msg
            for topic, suffix in ((T.TRACKING_ERROR, ''), (T.SIM_TRUE_TRACKING_ERROR, '_true')):
                m = msgs[topic]
                m.e1, m.e2, m.e3 = (float(s[f'e{i}{suffix}'][k]) for i in (1, 2, 3))
                m.valid = bool(s['e_valid'][k]) if not suffix else True
            js = msgs[T.JOINT_STATES]
            js.name = list(T.JOINT_NAMES)
            js.position = [float(s[f'th{i}'][k]) for i in (1, 2, 3)]
            we = msgs[T.WHEEL_ENCODERS]
            we.right_speed, we.left_speed = float(s['w_rw'][k]), float(s['w_lw'][k])
            gt = msgs[T.SIM_GROUND_TRUTH]
            gt.pose.pose.position.x, gt.pose.pose.position.y = float(s['X_P'][k]), float(s['Y_P'][k])
            gt.pose.pose.orientation.z = math.sin(s['Phi_P'][k] / 2)
            gt.pose.pose.orientation.w = math.cos(s['Phi_P'][k] / 2)
            gt.twist.twist.linear.x, gt.twist.twist.angular.z = float(s['v_P'][k]), float(s['w_P'][k])
            jv = msgs[T.ARM_JOINT_VELOCITY_CMD]
            jv.velocity = [float(s[f'th{i}_dot'][k]) for i in (1, 2, 3)]
            tq = msgs[T.BASE_WHEEL_TORQUE_CMD]
            tq.right_torque, tq.left_torque = float(s['tau_rw'][k]), float(s['tau_lw'][k])
            pm = msgs[T.PLATFORM_MOTION]
            pm.v, pm.w = float(s['v_P_est'][k]), float(s['w_P_est'][k])
            pm.valid = True
            pe = msgs[T.PLATFORM_ERROR]
            for key in ('e4', 'e5', 'e6', 'e4_dot', 'e5_dot', 'e6_dot', 's1', 's2', 'psi'):
                setattr(pe, key, float(s[key][k]))
            for topic, msg in msgs.items():
                w.write(topic, ns, serialize_message(msg))
    return path
