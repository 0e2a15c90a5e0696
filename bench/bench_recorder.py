#!/usr/bin/env python3
"""Benchmark the recorder: messages published vs received (recorded) at the graph's highest rate.

A publisher process publishes the sim graph's data topics (5 sensor topics, 3 commands, platform
error, 2 ground-truth topics, /clock: 12 topics, contract QoS: reliable, keep-last 10) at ``--rate``
steps per second (default 1000 Hz, the highest control rate) for ``--duration`` seconds, while the
installed ``wmm_sim recorder`` executable records them in its own process (as ``make sim`` runs it).
After a clean stop the bag is read back and counted. Prints the numbers, writes JSON to ``--out``:

    {"recorder": {"published": N, "received": M, "drops": N - M, "per_topic": {...},
                  "rate_hz": ..., "achieved_step_rate_hz": ..., "messages_per_s": ..., ...}}
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TOPIC_TYPES = {
    '/wmm/touch_sensor/raw': 'wmm_msgs/msg/TouchSensorRaw',
    '/wmm/tracking_error': 'wmm_msgs/msg/TrackingError',
    '/wmm/joint_states': 'sensor_msgs/msg/JointState',
    '/wmm/wheel_encoders': 'wmm_msgs/msg/WheelEncoders',
    '/wmm/odom': 'nav_msgs/msg/Odometry',
    '/wmm/arm/joint_velocity_cmd': 'wmm_msgs/msg/JointVelocityCommand',
    '/wmm/base/wheel_torque_cmd': 'wmm_msgs/msg/WheelTorqueCommand',
    '/wmm/platform_error': 'wmm_msgs/msg/PlatformError',
    '/wmm/sim/ground_truth': 'nav_msgs/msg/Odometry',
    '/wmm/sim/tracking_error': 'wmm_msgs/msg/TrackingError',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/wmm/platform/motion': 'wmm_msgs/msg/PlatformMotion',
}


def publisher(rate: float, duration: float, report: str) -> int:
    """Publisher mode: wait for the recorder on every topic, publish, write counts to ``report``."""
    import rclpy
    from rclpy.qos import QoSProfile
    from wmm_control import topics as T
    rclpy.init()
    node = rclpy.create_node('wmm_bench_publisher')
    qos = QoSProfile(depth=T.QOS_DEPTH)
    pubs = {t: node.create_publisher(T.message_class(ty), t, qos) for t, ty in TOPIC_TYPES.items()}
    msgs = {t: T.message_class(ty)() for t, ty in TOPIC_TYPES.items()}
    end = time.monotonic() + 60
    while any(p.get_subscription_count() < 1 for p in pubs.values()) and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)
    counts = {t: 0 for t in pubs}
    period = 1.0 / rate
    t0 = time.monotonic()
    k = 0
    while True:
        now = time.monotonic()
        if now - t0 >= duration:
            break
        ns = k * int(1e9 * period)
        for t, pub in pubs.items():
            m = msgs[t]
            stamp = m.clock if t == '/clock' else m.header.stamp
            stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)
            pub.publish(m)
            counts[t] += 1
        k += 1
        delay = t0 + k * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    elapsed = time.monotonic() - t0
    # keep the publishers alive until the recorder has everything (reliable: it is re-sent if lost)
    end = time.monotonic() + 5.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    Path(report).write_text(json.dumps({'counts': counts, 'steps': k, 'elapsed_s': elapsed}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', help='write the JSON here')
    ap.add_argument('--rate', type=float, default=1000.0, help='steps per second (every topic once per step)')
    ap.add_argument('--duration', type=float, default=300.0, help='seconds of publishing (issue: 5 minutes)')
    ap.add_argument('--quick', action='store_true', help='3 s instead of --duration')
    ap.add_argument('--executor', choices=('single',), default='single', help="the recorder's executor")
    ap.add_argument('--baseline-loop', action='store_true',
                    help="the recorder's loop before 2026-12-18 (drain, then an executor turn; WMM_SPIN_LOOP=executor)")
    ap.add_argument('--publisher-report', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    duration = 3.0 if args.quick else args.duration
    if args.publisher_report:
        return publisher(args.rate, duration, args.publisher_report)

    from wmm_sim.process_graph import executable_path
    from wmm_sim.dds_isolation import apply_local_dds_env
    domain = apply_local_dds_env()
    from wmm_sim.bag import BagReader
    with tempfile.TemporaryDirectory(prefix='wmm-bench-rec-') as tmp:
        tmp = os.environ.get('WMM_BENCH_KEEP', tmp)
        bag = Path(tmp) / 'bench_bag'
        report = Path(tmp) / 'pub.json'
        topics = '[' + ','.join(TOPIC_TYPES) + ']'
        from wmm_control.nodes.direct_wait import BASELINE_ENV
        rec_env = {k: v for k, v in os.environ.items() if k != BASELINE_ENV}
        if args.baseline_loop:
            rec_env[BASELINE_ENV] = 'executor'
        rec = subprocess.Popen([str(executable_path('wmm_sim', 'recorder')), '--executor', args.executor,
                                '--ros-args', '-p',
                                f'output:={bag}', '-p', f'topics:={topics}', '-p', 'capture_parameters_of:=[""]'],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True, env=rec_env)
        t_cpu0 = os.times()
        try:
            pub = subprocess.run([sys.executable, __file__, '--rate', str(args.rate), '--duration', str(duration),
                                  '--publisher-report', str(report)], text=True, timeout=duration + 180)
            rec.send_signal(signal.SIGINT)  # clean close (summary + final metadata.yaml)
            rec_log, _ = rec.communicate(timeout=60)
        finally:
            if rec.poll() is None:  # never leave the recorder behind
                os.killpg(rec.pid, signal.SIGKILL)
                rec.wait()
        t_cpu1 = os.times()
        if pub.returncode != 0 or not report.is_file():
            print('bench_recorder: publisher failed', file=sys.stderr)
            return 1
        sent = json.loads(report.read_text())
        reader = BagReader(bag)
        got = {t: reader.topics[t].message_count if t in reader.topics else 0 for t in TOPIC_TYPES}
        size = sum(f.stat().st_size for f in bag.iterdir())
    published = sum(sent['counts'].values())
    received = sum(got.values())
    res = {'recorder': {
        'published': published, 'received': received, 'drops': published - received,
        'per_topic': {t: {'published': sent['counts'][t], 'received': got[t]} for t in TOPIC_TYPES},
        'rate_hz': args.rate, 'topics': len(TOPIC_TYPES), 'duration_s': duration,
        'achieved_step_rate_hz': round(sent['steps'] / sent['elapsed_s'], 1),
        'messages_per_s': round(published / sent['elapsed_s'], 1),
        'bag_bytes': size, 'recorder_exit': rec.returncode, 'executor': args.executor,
        'loop': 'baseline (executor)' if args.baseline_loop else 'wait set + batch',
        'recorder_log_tail': rec_log[-600:] if published != received else '',
        'children_cpu_s': round((t_cpu1.children_user + t_cpu1.children_system)
                                - (t_cpu0.children_user + t_cpu0.children_system), 2),
        'domain_id': domain,
    }, 'notes': (f'{len(TOPIC_TYPES)} topics at {args.rate:g} Hz for {duration:g} s; the publisher reached '
                 f'{sent["steps"] / sent["elapsed_s"]:.0f} steps/s')}
    r = res['recorder']
    print(f'recorder: published {published}, received {received}, drops {r["drops"]} '
          f'({r["messages_per_s"]:.0f} msg/s, publisher at {r["achieved_step_rate_hz"]:.0f} of {args.rate:g} Hz)')
    for t, c in r['per_topic'].items():
        if c['published'] != c['received']:
            print(f'  {t}: published {c["published"]}, received {c["received"]}')
    if args.out:
        Path(args.out).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
