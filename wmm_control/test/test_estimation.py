"""Encoder-based platform motion estimate: quantisation at the welding speed quantified, the window
and observer estimators bounded at 50 Hz .. 1 kHz, the model input removes lag, bad input refused."""
import math

import pytest

from wmm_control.estimation import PlatformMotionEstimator
from wmm_control.kinematics import wheel_speeds
from wmm_control.params import Geometry, Inertia, load_profile
from wmm_control.platform_model import computed_torque

G = Geometry()
IN = Inertia()
TPR = 4096
V, W = 0.0075, 0.0075          # welding speed, 1 m radius


def _errors(est_factory, rate, v=V, w=W, T=20.0, after=5.0, tpr=TPR):
    """Max / rms error of (v, w) for constant motion sampled at `rate` with floor-quantised counts."""
    est = est_factory()
    wr, wl = wheel_speeds(v, w, G)
    ev, ew = [], []
    for k in range(int(T * rate) + 1):
        t = k / rate
        rt = math.floor((wr * t + 0.37) / (2 * math.pi) * tpr)     # arbitrary initial wheel angles
        lt = math.floor((wl * t + 1.91) / (2 * math.pi) * tpr)
        ve, we = est.update(rt, lt, tpr, t)
        if t >= after:
            ev.append(ve - v)
            ew.append(we - w)
    rms = lambda x: math.sqrt(sum(a * a for a in x) / len(x))
    return max(map(abs, ev)), rms(ev), max(map(abs, ew)), rms(ew)


class _Naive:
    """Per-sample differencing (what not to do), for comparison."""

    def __init__(self):
        self.last = None

    def update(self, r, l, tpr, t):
        if self.last is None:
            self.last = (r, l, t)
            return 0.0, 0.0
        r0, l0, t0 = self.last
        self.last = (r, l, t)
        k = 2 * math.pi / tpr / (t - t0)
        wr, wl = (r - r0) * k, (l - l0) * k
        return 0.5 * G.r * (wr + wl), 0.5 * G.r * (wr - wl) / G.b


@pytest.mark.parametrize('rate', [50.0, 100.0, 1000.0])
def test_quantisation_at_welding_speed_is_severe_and_handled(rate):
    naive = _errors(_Naive, rate)
    window = _errors(lambda: PlatformMotionEstimator(G, window_s=0.2, bandwidth=0.0), rate)
    obs = _errors(lambda: PlatformMotionEstimator(G, bandwidth=10.0, inertia=IN), rate)
    prod = _errors(lambda: PlatformMotionEstimator.from_profile(load_profile('production')), rate)
    print(f'\n{rate:g} Hz, {TPR} counts/rev, v = 7.5 mm/s: max |v error| [mm/s] naive {naive[0]*1e3:.2f}, '
          f'window 0.2 s {window[0]*1e3:.3f}, observer(10 rad/s) {obs[0]*1e3:.3f}, '
          f'production({load_profile("production").estimation.bandwidth:g} rad/s) {prod[0]*1e3:.3f}; '
          f'max |w error| [mrad/s] naive {naive[2]*1e3:.2f}, window {window[2]*1e3:.3f}, '
          f'observer {obs[2]*1e3:.3f}, production {prod[2]*1e3:.3f}')
    # one count per sample period: at 1 kHz that is 38 mm/s of v (5x the speed)
    one_count_v = 0.5 * G.r * (2 * math.pi / TPR) * rate
    assert naive[0] > 0.9 * one_count_v
    if rate >= 100:
        # per-sample differencing is useless here: the w error times the torch lever D = 0.48 m
        # exceeds the welding speed itself
        assert naive[2] * G.D > V
    # window differencing: bounded by one count per window (each wheel)
    assert window[0] <= G.r * (2 * math.pi / TPR) / 0.2 * 1.01
    # the observer at 10 rad/s: below 0.2 mm/s in v and 2 mrad/s in w (torch lever 0.48 m: < 1 mm/s);
    # production trades some of that for disturbance tracking (doc/derivation.md) but stays bounded
    assert obs[0] < 0.2e-3 and obs[2] < 2e-3
    assert obs[1] < window[1]
    assert prod[0] < 1e-3 and prod[2] < 6e-3


def test_window_error_integral_stays_within_one_count():
    """The window difference telescopes: the integrated v error stays below ~one count of travel."""
    est = PlatformMotionEstimator(G, window_s=0.2, bandwidth=0.0)
    wr, wl = wheel_speeds(V, 0.0, G)
    rate = 1000.0
    x_est, worst = 0.0, 0.0
    for k in range(int(30 * rate) + 1):
        t = k / rate
        v, _ = est.update(math.floor(wr * t / (2 * math.pi) * TPR), math.floor(wl * t / (2 * math.pi) * TPR),
                          TPR, t)
        if t > 1.0:                     # past the start-up (window not yet full)
            x_est += v / rate
            worst = max(worst, abs(x_est - V * (t - 1.0)))
    count = G.r * 2 * math.pi / TPR
    assert worst < 3 * count


def test_observer_with_model_has_no_lag_under_commanded_acceleration():
    """A commanded acceleration ramp: with the torques the observer tracks without lag; without
    them (and with the window) the estimate lags."""
    rate = 100.0
    dt = 1.0 / rate
    acc = (0.02, 0.05)                 # (v', w') commanded for 2 s
    res = {}
    for name, est in (('model', PlatformMotionEstimator(G, bandwidth=10.0, inertia=IN)),
                      ('no_model', PlatformMotionEstimator(G, bandwidth=10.0)),
                      ('window', PlatformMotionEstimator(G, window_s=0.2, bandwidth=0.0))):
        v = w = 0.0
        ar = al = 0.0
        worst = 0.0
        for k in range(int(3.0 * rate)):
            t = k * dt
            ve, we = est.update(math.floor(ar / (2 * math.pi) * TPR), math.floor(al / (2 * math.pi) * TPR),
                                TPR, t)
            if 0.5 < t < 2.0:
                worst = max(worst, abs(ve - v))
            a = acc if t < 2.0 else (0.0, 0.0)
            eta = wheel_speeds(v, w, G)
            est.set_torque(*computed_torque(a, eta, G, IN))
            # exact motion over dt with constant acceleration
            wr0, wl0 = eta
            v += a[0] * dt
            w += a[1] * dt
            wr1, wl1 = wheel_speeds(v, w, G)
            ar += 0.5 * (wr0 + wr1) * dt
            al += 0.5 * (wl0 + wl1) * dt
        res[name] = worst
    print(f'\nramp 20 mm/s^2: max |v error| model {res["model"]*1e3:.3f}, no model {res["no_model"]*1e3:.3f}, '
          f'window {res["window"]*1e3:.3f} mm/s')
    assert res['model'] < 0.3e-3
    assert res['window'] > 1.5e-3         # lags by acc * W/2 = 2 mm/s
    assert res['model'] < res['window']


def test_bad_input_is_refused_and_state_kept():
    est = PlatformMotionEstimator(G)
    est.update(0, 0, TPR, 0.0)
    est.update(10, 10, TPR, 0.01)
    with pytest.raises(ValueError, match='backwards'):
        est.update(11, 11, TPR, 0.005)
    with pytest.raises(ValueError, match='ticks_per_rev'):
        est.update(11, 11, 0, 0.02)
    with pytest.raises(ValueError, match='non-finite'):
        est.update(11, 11, TPR, math.nan)
    # a repeated stamp returns the last estimate; the estimator continues afterwards
    assert est.update(10, 10, TPR, 0.01) == (est.v, est.w)
    v, w = est.update(20, 20, TPR, 0.02)
    assert math.isfinite(v) and math.isfinite(w)
    with pytest.raises(ValueError):
        PlatformMotionEstimator(G, window_s=0.0)
    with pytest.raises(ValueError):
        PlatformMotionEstimator(G, bandwidth=-1.0)


def test_gap_restarts_and_reset():
    est = PlatformMotionEstimator(G, bandwidth=10.0, inertia=IN)
    wr, _ = wheel_speeds(V, 0.0, G)
    for k in range(200):
        t = k * 0.01
        tick = math.floor(wr * t / (2 * math.pi) * TPR)
        est.update(tick, tick, TPR, t)
    assert est.v == pytest.approx(V, abs=0.3e-3)
    v, w = est.update(tick + 1000, tick + 1000, TPR, 10.0)      # 8 s gap: restart, no spike
    assert (v, w) == (0.0, 0.0)
    est.reset()
    assert (est.v, est.w) == (0.0, 0.0)


def test_malformed_sample_is_a_clear_value_error():
    est = PlatformMotionEstimator(G)
    with pytest.raises(ValueError, match='must be numbers'):
        est.update('12', 0, TPR, 0.0)
    with pytest.raises(ValueError, match='must be numbers'):
        est.update(0, 0, None, 0.0)


@pytest.mark.parametrize('bandwidth', [30.0, 0.0])
@pytest.mark.parametrize('gap_s', [0.01, 0.3])
def test_counter_reset_restarts_the_estimator_instead_of_trusting_the_jump(bandwidth, gap_s):
    """Issue 14, finding 8: a board reset / reconnect makes the accumulated counts jump (to 0 here).
    The old estimator saw v_P = -27 m/s (10 ms gap) or -7.9 m/s (300 ms) and decayed through the
    plausible range for many steps. Now the jump is refused (EncoderJump, a ValueError: the platform
    node's fault) and the estimator restarts from rest at the new count: no implausible speed after."""
    from wmm_control.estimation import EncoderJump
    prof = load_profile('production')
    est = PlatformMotionEstimator(prof.geometry, window_s=0.2, bandwidth=bandwidth, inertia=prof.inertia)
    tpr, dt, g = 4096, 0.01, prof.geometry
    ticks_per_m = tpr / (2 * math.pi * g.r)
    t = 0.0
    for k in range(300):                       # 3 s at 7.5 mm/s
        t = k * dt
        n = round(0.0075 * t * ticks_per_m) + 500_000
        est.update(n, n, tpr, t)
    t_reset = t + gap_s
    with pytest.raises(EncoderJump, match='jump'):
        est.update(0, 0, tpr, t_reset)
    vs = []
    for k in range(1, 200):
        tk = t_reset + k * dt
        n = round(0.0075 * (tk - t_reset) * ticks_per_m)
        vs.append(est.update(n, n, tpr, tk)[0])
    assert max(abs(v) for v in vs) < 0.05, max(abs(v) for v in vs)   # never beyond the welding range
    assert abs(vs[-1] - 0.0075) < 0.003                                # and back on the true speed


def test_fast_but_plausible_motion_is_not_a_jump():
    prof = load_profile('production')
    est = PlatformMotionEstimator.from_profile(prof)
    tpr, dt = 4096, 0.001
    w = prof.estimation.max_wheel_speed * 0.9          # rad/s, just under the plausibility bound
    for k in range(200):
        n = round(w * k * dt / (2 * math.pi) * tpr)
        est.update(n, n, tpr, k * dt)
