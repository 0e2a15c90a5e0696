"""DeviceClockMapper: board device time -> host (ROS) time (ROS-free maths, wmm_drivers.conversions)."""
import math
import random

import pytest

from wmm_drivers.conversions import DeviceClockMapper

T = 0.01          # 100 Hz samples
O = 1234.5        # true offset host - device [s]


def run(mapper, n, delay, host=lambda x: x, start=0.0, o=O, drift=0.0):
    """Feed n samples taken every T; returns [(device s, true host time of sampling, stamp, received)]."""
    out = []
    for k in range(n):
        s = start + k * T
        true = s * (1.0 + drift) + o
        r = host(true + delay(k))
        t, _ = mapper.update(s, r)
        out.append((s, true, t, r))
    return out


def heavy_tail(seed):
    rng = random.Random(seed)
    # USB + scheduling: 0.2 ms floor, exponential body, and 5 % of samples 5-40 ms late
    return lambda k: 0.0002 + rng.expovariate(1 / 0.0005) + (rng.uniform(0.005, 0.04) if rng.random() < 0.05 else 0.0)


def test_stamps_keep_the_boards_spacing_despite_heavy_tailed_delays():
    rows = run(DeviceClockMapper(), 3000, heavy_tail(1))
    steady = rows[200:]
    errors = [t - true for s, true, t, r in steady]
    # constant bias (about the median delay), tiny wobble; the receive times jitter by tens of ms
    assert 0.0 < min(errors) and max(errors) < 0.002
    assert max(errors) - min(errors) < 0.0005
    recv_jitter = max(r - true for s, true, t, r in steady) - min(r - true for s, true, t, r in steady)
    assert recv_jitter > 0.02
    for (s0, _, t0, _), (s1, _, t1, _) in zip(steady, steady[1:]):
        assert t1 - t0 == pytest.approx(s1 - s0, abs=0.0005)


def test_clock_drift_is_followed():
    rows = run(DeviceClockMapper(window_s=1.0), 6000, lambda k: 0.0003, drift=100e-6)   # 100 ppm, 60 s
    assert all(abs(t - true - 0.0003) < 0.0002 for s, true, t, r in rows[100:])


def test_a_stepping_and_stalling_host_clock_sim_time():
    """A simulation's /clock: host time is the last published control step (10 ms steps), and it
    stands still for 100 ms now and then before catching up."""
    o = O + 0.0037                              # the board samples 3.7 ms into a control period

    def host(x):
        if 20.3 <= x - o < 20.38:               # stalled for 80 ms, then it jumps ahead
            x = 20.3 + o
        return math.floor(x / T) * T
    rows = run(DeviceClockMapper(), 4000, heavy_tail(2), host=host, o=o)
    errors = [t - true for s, true, t, r in rows[200:]]
    assert max(errors) - min(errors) < 0.003          # neither the steps nor the stall are in the stamps
    recv = [r - true for s, true, t, r in rows[200:]]
    assert max(recv) - min(recv) > 0.08
    assert all(abs(t - r) <= 0.1 + 1e-12 for s, true, t, r in rows)
    assert all(b[2] >= a[2] for a, b in zip(rows, rows[1:]))


def test_board_reset_restarts_the_estimate_and_stamps_never_go_back():
    m = DeviceClockMapper()
    first = run(m, 500, lambda k: 0.0003)
    # the board restarts: device time from 0 again, at host time just after the last sample
    last_t = first[-1][2]
    t, reset = m.update(0.0, first[-1][3] + T)
    assert reset and m.resets == 1 and t >= last_t
    o2 = first[-1][1] + T
    rows = run(m, 300, lambda k: 0.0003, start=T, o=o2)
    assert all(abs(t - true - 0.0003) < 1e-4 for s, true, t, r in rows[10:])


def test_a_restart_keeping_the_floor_never_stamps_behind_the_last_stamp():
    """The driver restarts the estimate (and its device-time unwrapping) after a board reset: with
    keep_floor the first stamp after it is not behind the last one, even when the host received it
    early against the old estimate; a plain reset forgets the floor (the old driver's bug)."""
    for keep, behind in ((True, False), (False, True)):
        m = DeviceClockMapper(max_error_s=0.1)
        rows = run(m, 200, lambda k: 0.08)              # a long constant delay: stamps lag 80 ms behind receipt
        last_t, last_r = rows[-1][2], rows[-1][3]
        m.reset(keep_floor=keep)
        t, _ = m.update(0.0, last_r - 0.05 + T)         # received soon after; minus max_error lands before last_t
        assert (t < last_t) is behind, (keep, t, last_t)


def test_device_clock_jumping_ahead_of_the_host_is_a_reset():
    m = DeviceClockMapper(jump_tolerance_s=1.0)
    rows = run(m, 100, lambda k: 0.0003)
    s, r = rows[-1][0], rows[-1][3]
    assert m.update(s + 2150.0, r + T)[1] is True        # 32-bit us clock restarted past half range
    assert m.update(s + 2150.0 + T, r + 2 * T)[1] is False


def test_host_clock_going_back_restarts_without_a_floor():
    m = DeviceClockMapper()
    rows = run(m, 200, lambda k: 0.0003)
    t, reset = m.update(rows[-1][0] + T, 5.0)           # a restarted simulation: /clock from ~0
    assert not reset and t == pytest.approx(5.0)


@pytest.mark.parametrize('kw', [dict(window_s=0), dict(max_error_s=-1), dict(jump_tolerance_s=float('nan')),
                                dict(window_s='1')])
def test_bad_parameters_are_refused(kw):
    with pytest.raises(ValueError):
        DeviceClockMapper(**kw)
