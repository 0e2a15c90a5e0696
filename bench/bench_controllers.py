#!/usr/bin/env python3
"""Benchmark the controllers: one step of the pure maths, the node glue in-process, and the lockstep
round trip through both node processes (each executor). Prints a table; JSON to --out.

    scripts/localnet.sh python bench/bench_controllers.py --out /tmp/controllers.json [--quick]

Figures (microseconds, median / p90 / min of batches):
- controller_step_us.manipulator / .platform / .estimator: ManipulatorController.step,
  PlatformController.step, PlatformMotionEstimator.update on floats.
- glue_step_us.manipulator / .platform: the node's callbacks for one stamp in-process (sensor and
  feedback callbacks, checks, maths, message filling and publish; no DDS transport, no executor).
- node_round_trip_us.<executor>: publish one stamp's sensor set from this process and receive both
  nodes' commands (DDS, executors, both nodes' Python); the nodes run as processes.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

from bench_common import use_test_support

NS = 1_000_000_000


def summary(samples_us):
    s = sorted(samples_us)
    return {'median': round(statistics.median(s), 3), 'p90': round(s[int(0.9 * (len(s) - 1))], 3),
            'min': round(s[0], 3), 'n': len(s)}


def batches(fn, n_batches, per_batch):
    """Per-call time [us] of fn(i) in each batch of per_batch calls."""
    out = []
    i = 0
    for _ in range(n_batches):
        t0 = time.perf_counter()
        for _ in range(per_batch):
            fn(i)
            i += 1
        out.append((time.perf_counter() - t0) / per_batch * 1e6)
    return out


def bench_maths(n_batches, per_batch):
    from wmm_control import params
    from wmm_control.estimation import PlatformMotionEstimator
    from wmm_control.manipulator_controller import ManipulatorController
    from wmm_control.sliding_mode import PlatformController
    prof = params.load_profile('production')
    mc, pc = ManipulatorController(prof), PlatformController(prof)
    est = PlatformMotionEstimator.from_profile(prof)
    th0 = params.GOOD_POSTURE

    def manip(i):
        s = math.sin(i * 1e-3)
        mc.step((0.004 * s, 0.006, -0.1 * s), (th0[0] + 0.01 * s, th0[1], th0[2]), 0.0075, 0.01 * s, 0.01)

    def plat(i):
        s = math.sin(i * 1e-3)
        pc.step((th0[0] + 0.01 * s, th0[1], th0[2]), (0.01 * s, -0.02, 0.005), 0.0075, 0.01 * s, 0.01)

    def estim(i):
        est.update(2 * i, 2 * i - i // 7, 4096, i * 0.01)
    return {'manipulator': summary(batches(manip, n_batches, per_batch)),
            'platform': summary(batches(plat, n_batches, per_batch)),
            'estimator': summary(batches(estim, n_batches, per_batch))}


def bench_glue(n_steps):
    """Both nodes in this process; call their subscription callbacks directly for each stamp."""
    import rclpy
    from sensor_msgs.msg import JointState
    from wmm_msgs.msg import JointVelocityCommand, PlatformMotion, TrackingError, WheelEncoders

    from wmm_control import topics
    from wmm_control.nodes.manipulator_controller import ManipulatorControllerNode
    from wmm_control.nodes.platform_controller import PlatformControllerNode
    ctx = rclpy.Context()
    rclpy.init(args=['bench', '--ros-args', '-p', 'trigger:=synced'], context=ctx)
    try:
        m = ManipulatorControllerNode(context=ctx)
        p = PlatformControllerNode(context=ctx)
        mcb = {s.topic_name: s.callback for s in m.subscriptions}
        pcb = {s.topic_name: s.callback for s in p.subscriptions}
        te = TrackingError(e1=0.004, e2=0.006, e3=-0.1, valid=True)
        js = JointState(name=list(topics.JOINT_NAMES), position=[0.78, 1.57, -0.78])
        enc = WheelEncoders(ticks_per_rev=4096, valid=True)
        fbm, fbj = PlatformMotion(valid=True), JointVelocityCommand()
        tm, tp = [], []
        for k in range(n_steps):
            t = 1000 * NS + k * 10_000_000
            sec, nsec = divmod(t, NS)
            for x in (te, js, enc):
                x.header.stamp.sec, x.header.stamp.nanosec = sec, nsec
            enc.right_ticks = enc.left_ticks = 2 * k
            if k:
                fbm.header.stamp.sec, fbm.header.stamp.nanosec = divmod(t - 10_000_000, NS)
                fbj.header.stamp.sec, fbj.header.stamp.nanosec = divmod(t - 10_000_000, NS)
            t0 = time.perf_counter()
            if k:
                mcb[topics.PLATFORM_MOTION](fbm)
            mcb[topics.TRACKING_ERROR](te)
            mcb[topics.JOINT_STATES](js)
            t1 = time.perf_counter()
            if k:
                pcb[topics.ARM_JOINT_VELOCITY_CMD](fbj)
            pcb[topics.JOINT_STATES](js)
            pcb[topics.WHEEL_ENCODERS](enc)
            pcb[topics.TRACKING_ERROR](te)
            t2 = time.perf_counter()
            tm.append((t1 - t0) * 1e6)
            tp.append((t2 - t1) * 1e6)
        assert m.steps == n_steps and p.steps == n_steps and m.safe_steps == 0 and p.safe_steps == 0, \
            (m.steps, p.steps, m.safe_steps, p.safe_steps)
        m.destroy_node()
        p.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return {'manipulator': summary(tm), 'platform': summary(tp)}


def bench_round_trip(executor_name, n_steps, log_dir):
    """Both nodes as processes (synced, --executor executor_name); this process plays the sim."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    use_test_support()
    from wmm_test_support.lockstep_probe import LockstepProbe, SensorSet
    from wmm_sim.process_graph import RosGraph
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    graph = RosGraph(Path(log_dir) / executor_name)
    try:
        for exe in ('manipulator_controller', 'platform_controller'):
            graph.start('wmm_control', exe, name=exe, params={'trigger': 'synced', 'input_timeout_s': 0.1},
                        extra_args=['--executor', executor_name])
        node = rclpy.create_node('bench_controllers_probe', context=ctx)
        ex = EventsExecutor(context=ctx)
        ex.add_node(node)
        probe = LockstepProbe(node, executor=ex)
        probe.wait_connected(report=graph.report)
        probe.warm_up(100_000 * NS, SensorSet(e=(0.004, 0.006, -0.1)), report=graph.report)
        samples = []
        t0 = 1000 * NS
        for k in range(n_steps):
            s = SensorSet(e=(0.004, 0.006, -0.1), ticks=(2 * k, 2 * k))
            a = time.perf_counter()
            out = probe.step(t0 + k * 10_000_000, s, timeout=10.0, report=graph.report)
            samples.append((time.perf_counter() - a) * 1e6)
        safe = sum(1 for o in out.values() if getattr(o, 'safe_stop', False))
        node.destroy_node()
        return dict(summary(samples), safe_stop_at_end=safe)
    finally:
        graph.stop_all()
        rclpy.shutdown(context=ctx)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', required=True, help='JSON output path')
    ap.add_argument('--quick', action='store_true', help='fewer repetitions')
    ap.add_argument('--no-graph', action='store_true', help='skip the process round trip')
    a = ap.parse_args(argv)
    from wmm_sim.dds_isolation import apply_local_dds_env
    apply_local_dds_env()
    n_batches, per_batch, n_glue, n_rt = (20, 200, 500, 100) if a.quick else (50, 1000, 3000, 500)
    res = {'controller_step_us': bench_maths(n_batches, per_batch)}
    res['glue_step_us'] = bench_glue(n_glue)
    if not a.no_graph:
        with tempfile.TemporaryDirectory() as tmp:
            rt = {ex: bench_round_trip(ex, n_rt, tmp) for ex in ('events', 'single')}
        rt['choice'] = min(('events', 'single'), key=lambda e: rt[e]['median'])
        res['node_round_trip_us'] = rt
    res['notes'] = ('controller_step_us: pure maths per call; glue_step_us: one stamp through a node\'s '
                    'callbacks in-process (incl. publish); node_round_trip_us: sensors out -> both commands '
                    'back through DDS (2 node processes + this one on a shared machine)')
    print(f"{'figure':44s} {'median':>9s} {'p90':>9s} {'min':>9s}  [us]")
    for group in ('controller_step_us', 'glue_step_us', 'node_round_trip_us'):
        for k, v in res.get(group, {}).items():
            if isinstance(v, dict):
                print(f"{group + '.' + k:44s} {v['median']:9.2f} {v['p90']:9.2f} {v['min']:9.2f}")
    Path(a.out).write_text(json.dumps(res, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
