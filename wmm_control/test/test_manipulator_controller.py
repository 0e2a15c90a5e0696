"""Kinematic controller: exact error dynamics E_T' = -K E_T (Eq. 24), singularity safety, limits,
the seam-rate estimate, input validation."""
import dataclasses
import math
import random
import time

import pytest

from wmm_control.errors import tracking_error
from wmm_control.kinematics import arm_jacobian, torch_world_pose
from wmm_control.manipulator_controller import ManipulatorController
from wmm_control.params import GOOD_POSTURE, load_profile

PAPER = load_profile('paper')
PROD = load_profile('production')


def _wide(p, **lim):
    """Profile with limits that never bind (for the exact error-dynamics test)."""
    kw = dict(max_joint_rate=20.0, singular_sin_theta2=0.05)
    kw.update(lim)
    return dataclasses.replace(p, limits=dataclasses.replace(p.limits, **kw))


def _exact_error(t, state):
    """E_T at time t for a platform moving on an exact arc (v, w), joints moving with constant
    rates, and a reference point moving at v_R with constant turn rate w_R (all exact kinematics)."""
    P0, v, w, th0, thd, R0, v_R, w_R, g = state

    def arc(p0, v, w, t):
        phi = p0[2] + w * t
        if abs(w) < 1e-12:
            return (p0[0] + v * t * math.cos(p0[2]), p0[1] + v * t * math.sin(p0[2]), phi)
        return (p0[0] + v / w * (math.sin(phi) - math.sin(p0[2])),
                p0[1] - v / w * (math.cos(phi) - math.cos(p0[2])), phi)

    P = arc(P0, v, w, t)
    th = [a + b * t for a, b in zip(th0, thd)]
    return tracking_error(arc(R0, v_R, w_R, t), torch_world_pose(P, th, g))


@pytest.mark.parametrize('profile', [PAPER, PROD], ids=['paper', 'production'])
def test_exact_error_dynamics_along_random_states(profile):
    """Apply the commanded theta' to the exact plant kinematics: dE_T/dt = -K E_T (finite differences)."""
    p = _wide(profile)
    g = p.geometry
    K = (p.manipulator.k1, p.manipulator.k2, p.manipulator.k3)
    rng = random.Random(7)
    h = 1e-5
    checked = 0
    for _ in range(300):
        th = tuple(x + rng.uniform(-0.5, 0.5) for x in GOOD_POSTURE)
        if abs(math.sin(th[1])) < 0.3:
            continue
        P0 = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi))
        v, w = rng.uniform(-0.02, 0.02), rng.uniform(-0.1, 0.1)
        w_R = rng.uniform(-0.05, 0.05)
        # reference near the torch: E_T of a few mm / degrees
        E = torch_world_pose(P0, th, g)
        e_true = (rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(-0.3, 0.3))
        c, s = math.cos(E[2]), math.sin(E[2])
        R0 = (E[0] + c * e_true[0] - s * e_true[1], E[1] + s * e_true[0] + c * e_true[1], E[2] + e_true[2])
        ctrl = ManipulatorController(p)
        cmd = ctrl.step(e_true, th, v, w, 0.01, w_R=w_R)
        assert not cmd.saturated and not cmd.near_singular
        state = (P0, v, w, th, cmd.theta_dot, R0, p.v_R, w_R, g)
        e0 = _exact_error(0.0, state)
        assert e0 == pytest.approx(e_true, abs=1e-12)
        ep, em = _exact_error(h, state), _exact_error(-h, state)
        for i in range(3):
            rate = (ep[i] - em[i]) / (2 * h)
            assert rate == pytest.approx(-K[i] * e0[i], abs=2e-9), (i, e0, cmd)
        checked += 1
    assert checked > 100


def test_zero_error_gives_pure_feed_forward():
    """E_T = 0 on a straight seam with the platform at rest: the torch moves at v_R along its heading."""
    p = PROD
    ctrl = ManipulatorController(p)
    cmd = ctrl.step((0.0, 0.0, 0.0), GOOD_POSTURE, 0.0, 0.0, 0.01, w_R=0.0)
    J = arm_jacobian(GOOD_POSTURE, p.geometry)
    vel = [sum(J[i][j] * cmd.theta_dot[j] for j in range(3)) for i in range(3)]
    assert vel == pytest.approx([p.v_R, 0.0, 0.0], abs=1e-15)
    # and when the platform carries the torch at v_R, the arm stands still
    cmd = ctrl.step((0.0, 0.0, 0.0), GOOD_POSTURE, p.v_R, 0.0, 0.01, w_R=0.0)
    assert cmd.theta_dot == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)


@pytest.mark.parametrize('th2', [0.0, 1e-12, -1e-9, 1e-4, 0.05, math.pi, math.pi - 1e-10, -math.pi + 0.02])
def test_near_singularity_finite_limited_and_flagged(th2):
    p = PROD
    ctrl = ManipulatorController(p)
    for e in [(0.004, 0.006, -0.26), (0.0, 0.0, 0.0), (-0.02, 0.03, 0.5)]:
        th = (0.7, th2, 0.3)
        cmd = ctrl.step(e, th, 0.0075, 0.01, 0.01, w_R=0.0)
        assert all(math.isfinite(x) for x in cmd.theta_dot)
        assert cmd.near_singular
        assert max(abs(x) for x in cmd.theta_dot) <= p.limits.max_joint_rate * (1 + 1e-12)
        # the torch angle row is kept exactly unless the rates had to be scaled
        if not cmd.saturated:
            assert sum(cmd.theta_dot) == pytest.approx(cmd.w_Ed - 0.01, abs=1e-12)


def test_damped_least_squares_is_continuous_at_the_threshold():
    p = PROD
    thr = p.limits.singular_sin_theta2
    a = math.asin(thr)
    ctrl = ManipulatorController(_wide(p, singular_sin_theta2=thr))
    e = (0.003, -0.002, 0.1)
    out = ctrl.step(e, (0.9, a + 1e-9, -0.5), 0.005, 0.02, 0.01, w_R=0.0)
    inn = ctrl.step(e, (0.9, a - 1e-9, -0.5), 0.005, 0.02, 0.01, w_R=0.0)
    assert not out.near_singular and inn.near_singular
    assert inn.theta_dot == pytest.approx(out.theta_dot, rel=1e-6, abs=1e-9)


def test_joint_rate_limit_scales_uniformly_and_flags():
    p = PROD
    wide = ManipulatorController(_wide(p))
    lim = ManipulatorController(p)
    e = (0.2, -0.3, 1.0)           # absurd error: large rates
    th = (0.6, 1.2, -0.4)
    free = wide.step(e, th, 0.0, 0.0, 0.01, w_R=0.0)
    cmd = lim.step(e, th, 0.0, 0.0, 0.01, w_R=0.0)
    assert cmd.saturated and not free.saturated
    assert max(abs(x) for x in cmd.theta_dot) == pytest.approx(p.limits.max_joint_rate)
    k = cmd.scale
    assert 0 < k < 1
    assert cmd.theta_dot == pytest.approx(tuple(k * x for x in free.theta_dot), rel=1e-12)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused(bad):
    ctrl = ManipulatorController(PROD)
    with pytest.raises(ValueError, match='non-finite'):
        ctrl.step((bad, 0.0, 0.0), GOOD_POSTURE, 0.0, 0.0, 0.01)
    with pytest.raises(ValueError, match='non-finite'):
        ctrl.step((0.0, 0.0, 0.0), (0.1, bad, 0.0), 0.0, 0.0, 0.01)
    with pytest.raises(ValueError, match='non-finite'):
        ctrl.step((0.0, 0.0, 0.0), GOOD_POSTURE, bad, 0.0, 0.01)
    with pytest.raises(ValueError):
        ctrl.step((0.0, 0.0, 0.0), GOOD_POSTURE, 0.0, 0.0, 0.0)
    # the controller still works afterwards
    assert all(math.isfinite(x) for x in ctrl.step((0.0, 0.0, 0.0), GOOD_POSTURE, 0.0, 0.0, 0.01).theta_dot)


def _kinematic_loop(p, rate_hz, T, w_R_true, v_P=0.006, w_P=0.004, e0=(0.004, 0.006, -0.26),
                    q_angle=0.0, seed=0):
    """Exact kinematics: platform on a constant (v_P, w_P) arc, arm driven by the commanded rates,
    reference on an arc (v_R, w_R_true); controller estimates w_R. Returns (times, errors, w_R_hats)."""
    g = p.geometry
    rng = random.Random(seed)
    ctrl = ManipulatorController(p)
    dt = 1.0 / rate_hz
    P = [0.0, 0.0, 0.0]
    th = list(GOOD_POSTURE)
    E = torch_world_pose(P, th, g)
    c, s = math.cos(E[2]), math.sin(E[2])
    R = [E[0] + c * e0[0] - s * e0[1], E[1] + s * e0[0] + c * e0[1], E[2] + e0[2]]
    ts, es, ws = [], [], []
    for k in range(int(T * rate_hz)):
        e = tracking_error(R, torch_world_pose(P, th, g))
        em = e if q_angle == 0 else (e[0], e[1], round(e[2] / q_angle + rng.gauss(0, 0.5)) * q_angle)
        cmd = ctrl.step(em, th, v_P, w_P, dt)
        ts.append(k * dt); es.append(e); ws.append(cmd.w_R_hat)
        # exact arcs over dt
        for pose, v, w in ((P, v_P, w_P), (R, p.v_R, w_R_true)):
            phi = pose[2] + w * dt
            if abs(w) > 1e-12:
                pose[0] += v / w * (math.sin(phi) - math.sin(pose[2]))
                pose[1] -= v / w * (math.cos(phi) - math.cos(pose[2]))
            else:
                pose[0] += v * dt * math.cos(pose[2]); pose[1] += v * dt * math.sin(pose[2])
            pose[2] = phi
        th = [a + dt * b for a, b in zip(th, cmd.theta_dot)]
    return ts, es, ws


@pytest.mark.parametrize('rate', [50.0, 1000.0])
def test_seam_rate_estimate_converges_and_errors_vanish(rate):
    p = PROD
    w_R = p.v_R / 0.5                        # arc of radius 0.5 m
    q = math.radians(120.0) / 4095           # rotary-pot quantum of the touch sensor
    ts, es, ws = _kinematic_loop(p, rate, 12.0, w_R, q_angle=q)
    late = [i for i, t in enumerate(ts) if t > 8.0]
    assert max(abs(ws[i] - w_R) for i in late) < 0.2 * w_R
    assert max(abs(es[i][2]) for i in late) < math.radians(0.1)
    assert max(abs(es[i][1]) for i in late) < 1e-4
    # without the estimate (w_R_tau = 0, feed-forward 0) a constant e3 offset of w_R / k3 remains
    p0 = dataclasses.replace(p, manipulator=dataclasses.replace(p.manipulator, w_R_tau=0.0))
    ts, es, ws = _kinematic_loop(p0, rate, 12.0, w_R)
    assert all(w == 0.0 for w in ws)
    assert es[-1][2] == pytest.approx(w_R / p.manipulator.k3, rel=0.02)


def test_reset_forgets_estimate():
    p = PROD
    ctrl = ManipulatorController(p)
    for k in range(200):
        ctrl.step((0.0, 0.0, 0.001 * k), GOOD_POSTURE, 0.0, 0.0, 0.01)
    assert ctrl.w_R_hat != 0.0
    ctrl.reset()
    assert ctrl.w_R_hat == p.manipulator.w_R_feedforward


def test_benchmark_step_time():
    """Benchmark (prints, no assertion on time): microseconds per controller step."""
    ctrl = ManipulatorController(PROD)
    n = 20000
    e, th = (0.001, 0.002, -0.01), (0.8, 1.5, -0.7)
    t0 = time.perf_counter()
    for _ in range(n):
        ctrl.step(e, th, 0.0075, 0.001, 0.01)
    us = (time.perf_counter() - t0) / n * 1e6
    print(f'\nManipulatorController.step: {us:.2f} us/step')
    assert us > 0


@pytest.mark.parametrize('e, theta', [((0.0, 0.0), GOOD_POSTURE), (None, GOOD_POSTURE),
                                      ((0.0, 0.0, 0.0), (0.1, 'x', 0.0)), ((0.0, 0.0, 0.0), (1, 2, 3, 4))])
def test_malformed_input_is_a_clear_value_error(e, theta):
    with pytest.raises(ValueError, match='3 finite numbers'):
        ManipulatorController(PROD).step(e, theta, 0.0, 0.0, 0.01)


def test_set_applied_keeps_the_seam_rate_estimate_right_through_a_stop():
    """The arm is stopped for 1 s (zeros applied instead of the command) on a straight seam with the
    platform at rest: told so, the estimate stays ~0; not told, it is disturbed."""
    p = PROD
    g = p.geometry

    def run(tell):
        ctrl = ManipulatorController(p)
        th = list(GOOD_POSTURE)
        P = (0.0, 0.0, 0.0)
        E = torch_world_pose(P, th, g)
        R = [E[0], E[1] + 0.002, E[2] + 0.05]
        dt, worst = 0.01, 0.0
        for k in range(600):
            e = tracking_error(R, torch_world_pose(P, th, g))
            cmd = ctrl.step(e, th, 0.0, 0.0, dt)
            thd = cmd.theta_dot
            if 20 <= k < 120:               # safe stop: nothing moves
                thd = (0.0, 0.0, 0.0)
                if tell:
                    ctrl.set_applied(thd)
            th = [a + dt * b for a, b in zip(th, thd)]
            R[0] += p.v_R * dt if not 20 <= k < 120 else 0.0
            if k > 20:
                worst = max(worst, abs(cmd.w_R_hat))
        return worst

    told, untold = run(True), run(False)
    print(f"\nmax |w_R_hat| told {told:.2e}, untold {untold:.2e} rad/s")
    assert told < 1e-3
    assert untold > 0.01           # a false seam rate of the order of k3 e3
