#!/usr/bin/env python3
"""Benchmark the board protocol and the drivers.

- decoder_frames_per_s: wmm_drivers.protocol.FrameDecoder on a realistic mixed stream (touch, joint,
  base samples) fed in 64-byte reads; also with 5 % corrupted frames (decoder_with_faults_frames_per_s)
  and encode_frames_per_s.
- driver_latency_ms: touch board emulator (pty) -> touch_sensor_driver process -> /wmm/touch_sensor/raw
  at a probe: receive time minus the sample's device time (same monotonic clock, same process as the
  emulator), with the board streaming at --rate (default 500 Hz: the rate of the target). command_latency_ms: probe publishes /wmm/base/wheel_torque_cmd -> base_driver -> pty ->
  base board emulator applies it.
- driver_stages_ms: where the driver latency goes, at the same rate: the real touch_sensor_driver node
  in a child process with its reader thread instrumented (wrapped, nothing changed), timed from the
  sample's device time to (1) the reader thread returning from select with the bytes, (2) the decoded
  sample reaching the driver's handler, (3) both messages published. The rest of driver_latency_ms
  is DDS delivery and the probe's executor.
Prints the numbers and writes JSON to --out. Run through scripts/localnet.sh (it starts rclpy).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import sys
import tempfile
import time

from bench_common import use_test_support


def stats(values):
    values = sorted(values)
    p = lambda q: values[min(len(values) - 1, int(q * len(values)))]
    return {'min': values[0], 'median': statistics.median(values), 'p99': p(0.99), 'max': values[-1],
            'n': len(values)}


def bench_decoder(reps: int, n_frames: int) -> dict:
    from wmm_drivers import protocol as P
    rng = random.Random(1)
    msgs = []
    for k in range(n_frames):
        kind = k % 3
        if kind == 0:
            msgs.append(P.TouchSample(k, k * 10000, rng.randrange(4096), rng.randrange(4096), rng.randrange(4096), 4095))
        elif kind == 1:
            msgs.append(P.JointSample(k, k * 10000, tuple(rng.randrange(16384) for _ in range(3)), 0))
        else:
            msgs.append(P.BaseSample(k, k * 10000, rng.randrange(-2 ** 31, 2 ** 31), rng.randrange(-2 ** 31, 2 ** 31),
                                     0.5, -0.5, 0))
    t0 = time.perf_counter()
    frames = [P.encode(m) for m in msgs]
    encode_rate = n_frames / (time.perf_counter() - t0)
    stream = b''.join(frames)
    bad = bytearray()
    for f in frames:
        f = bytearray(f)
        if rng.random() < 0.05:
            f[rng.randrange(len(f) - 1)] ^= 0x5A or 1
        bad += f
    chunks = [stream[i:i + 64] for i in range(0, len(stream), 64)]
    bad_chunks = [bytes(bad[i:i + 64]) for i in range(0, len(bad), 64)]
    clean, faulty = [], []
    for _ in range(reps):
        for src, out in ((chunks, clean), (bad_chunks, faulty)):
            dec = P.FrameDecoder()
            t0 = time.perf_counter()
            n = 0
            for c in src:
                n += len(dec.feed(c))
            out.append(n / (time.perf_counter() - t0))
        assert dec.frames_ok + dec.rejected_total >= n_frames * 0.9
    return {'decoder_frames_per_s': stats(clean), 'decoder_with_faults_frames_per_s': stats(faulty),
            'encode_frames_per_s': encode_rate, 'frame_bytes_mean': len(stream) / n_frames}


def bench_driver_latency(n_samples: int, rate_hz: float = 500.0) -> dict:
    from wmm_sim.dds_isolation import apply_local_dds_env
    apply_local_dds_env()
    import rclpy
    from wmm_control import topics
    use_test_support()
    from wmm_test_support.graph_probe import GraphProbe, wait_until
    from wmm_sim.process_graph import RosGraph
    from wmm_sim import emulators as E
    from wmm_msgs.msg import TouchSensorRaw, WheelTorqueCommand

    class TimedBase(E.BaseBoardEmulator):
        """Records when each command is applied (monotonic clock of this process)."""
        applied_at = {}

        def _apply_command(self, msg):
            super()._apply_command(msg)
            self.applied_at.setdefault(round(msg.right_torque, 4), time.monotonic())

    tmp = tempfile.mkdtemp(prefix='wmm_bench_decoder_')
    touch = E.TouchBoardEmulator(os.path.join(tmp, 'touch'), rate_hz=rate_hz).start()
    # the driver refuses a board whose motor watchdog exceeds max_board_watchdog_ms (250 ms)
    base = TimedBase(os.path.join(tmp, 'base'), watchdog_s=0.2).start()
    rclpy.init()
    node = rclpy.create_node('bench_decoder_probe')
    probe = GraphProbe(node)
    sensor_lat, cmd_lat = [], []
    graph = RosGraph(os.path.join(tmp, 'logs'))
    try:
        def on_raw(msg):
            sensor_lat.append((time.monotonic() - (touch._t0 + msg.device_time_us * 1e-6)) * 1e3)
        node.create_subscription(TouchSensorRaw, topics.TOUCH_SENSOR_RAW, on_raw, 100)
        pub = node.create_publisher(WheelTorqueCommand, topics.BASE_WHEEL_TORQUE_CMD, 10)
        graph.start('wmm_drivers', 'touch_sensor_driver', name=topics.TOUCH_SENSOR_DRIVER,
                    params={'port': touch.path, 'autostart': True})
        graph.start('wmm_drivers', 'base_driver', name=topics.BASE_DRIVER,
                    params={'port': base.path, 'autostart': True, 'command_timeout_s': 5.0,
                            # the driver forwards only its expected publisher's commands: this probe's
                            'expected_publisher': 'bench_decoder_probe'})
        probe.wait_for_subscribers(topics.BASE_WHEEL_TORQUE_CMD, graph=graph)
        wait_until(lambda: len(sensor_lat) > 20, 30, probe.spin, 'touch samples', on_timeout=graph.report)
        sensor_lat.clear()
        wait_until(lambda: len(sensor_lat) >= n_samples, 60 + n_samples / rate_hz, probe.spin, 'latency samples')
        def command(tau):
            """Stamped now: the driver refuses an unstamped (or stale) command."""
            m = WheelTorqueCommand(right_torque=tau, left_torque=0.0)
            m.header.stamp = node.get_clock().now().to_msg()
            pub.publish(m)

        # warm-up command until the base driver forwards, then timed ones
        wait_until(lambda: (command(0.0001), base.applied_at)[1], 30, probe.spin, 'first command')
        for k in range(1, n_samples // 4 + 1):
            tau = round(0.001 * k, 4)
            t_pub = time.monotonic()
            command(tau)
            wait_until(lambda: tau in base.applied_at, 5, probe.spin, 'command applied')
            cmd_lat.append((base.applied_at[tau] - t_pub) * 1e3)
    finally:
        graph.stop_all()
        node.destroy_node()
        rclpy.shutdown()
        touch.stop()
        base.stop()
    return {'driver_latency_ms': stats(sensor_lat), 'command_latency_ms': stats(cmd_lat),
            'driver_latency_rate_hz': rate_hz}


_STAGES_CHILD = r'''
import json, sys, time
import rclpy
from wmm_drivers import serial_link as SL
from wmm_drivers.nodes import touch_sensor_driver as TD
port, t0, seconds = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
rows, woke = [], [0.0]
read = SL.BoardLink._read_available
def timed_read(self, fd):
    data = read(self, fd)
    woke[0] = time.monotonic()
    return data
SL.BoardLink._read_available = timed_read
handle = TD.TouchSensorDriver.handle_sample
def timed_handle(self, msg):
    t_in = time.monotonic()
    handle(self, msg)
    dev = t0 + msg.device_time_us * 1e-6
    rows.append((woke[0] - dev, t_in - dev, time.monotonic() - dev))
TD.TouchSensorDriver.handle_sample = timed_handle
rclpy.init(args=['--ros-args', '-p', 'port:=' + port, '-p', 'autostart:=true'])
node = TD.TouchSensorDriver()
end = time.monotonic() + seconds
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
node._close()
node.destroy_node()
rclpy.shutdown()
print(json.dumps(rows))
'''


def bench_driver_stages(n_samples: int, rate_hz: float = 500.0) -> dict:
    import subprocess
    from wmm_sim import emulators as E
    tmp = tempfile.mkdtemp(prefix='wmm_bench_stages_')
    touch = E.TouchBoardEmulator(os.path.join(tmp, 'touch'), rate_hz=rate_hz).start()
    try:
        out = subprocess.run([sys.executable, '-c', _STAGES_CHILD, touch.path, repr(touch._t0),
                              str(2.0 + n_samples / rate_hz)], capture_output=True, text=True, timeout=120)
    finally:
        touch.stop()
    rows = json.loads(out.stdout.strip().splitlines()[-1])[int(rate_hz):]   # skip the first second
    names = ('device_time_to_reader_awake', 'device_time_to_handler', 'device_time_to_published')
    return {'driver_stages_ms': {k: stats([r[i] * 1e3 for r in rows]) for i, k in enumerate(names)}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True, help='JSON output path')
    ap.add_argument('--quick', action='store_true', help='fewer frames / samples')
    ap.add_argument('--rate', type=float, default=500.0, help='sample rate of the board in the latency run [Hz]')
    ap.add_argument('--no-ros', action='store_true', help='decoder only (no driver latency)')
    args = ap.parse_args(argv)
    res = bench_decoder(reps=3 if args.quick else 7, n_frames=3000 if args.quick else 30000)
    print(f"decoder: {res['decoder_frames_per_s']['median']:.0f} frames/s "
          f"(with 5 % corrupted frames {res['decoder_with_faults_frames_per_s']['median']:.0f}); "
          f"encode {res['encode_frames_per_s']:.0f} frames/s", flush=True)
    if not args.no_ros:
        lat = bench_driver_latency(200 if args.quick else 5000, args.rate)
        res.update(lat)
        stages = bench_driver_stages(200 if args.quick else 5000, args.rate)
        res.update(stages)
        for k, v in stages['driver_stages_ms'].items():
            print(f"  {k.replace('_', ' ')}: median {v['median']:.3f} ms, p99 {v['p99']:.3f} ms", flush=True)
        d, c = lat['driver_latency_ms'], lat['command_latency_ms']
        print(f"driver latency at {args.rate:g} Hz (board sample -> ROS topic): median {d['median']:.2f} ms, p99 {d['p99']:.2f} ms; "
              f"command latency (ROS -> board): median {c['median']:.2f} ms, p99 {c['p99']:.2f} ms", flush=True)
    with open(args.out, 'w') as f:
        json.dump(res, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
