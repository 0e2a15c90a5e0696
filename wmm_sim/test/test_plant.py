"""Plant: the inner loop equals platform_model, energy/kinematics sanity, RK4 order, rate independence."""
import importlib
import math
import sys

if getattr(sys.modules.get('wmm_sim'), '__file__', None) is None:   # see test_seams.py
    sys.modules.pop('wmm_sim', None)
    importlib.import_module('wmm_sim')

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from wmm_control import kinematics  # noqa: E402
from wmm_control.params import GOOD_POSTURE, Geometry, Inertia  # noqa: E402
from wmm_control.platform_model import wheel_accelerations  # noqa: E402
from wmm_sim.plant import Disturbance, DisturbanceSignal, Plant, PlantConfig, PlantState  # noqa: E402

G = Geometry()
INERTIA = Inertia()


def reference_rk4(y, tau, f_of_t, t0, T, n):
    """Textbook RK4 on (X, Y, Phi, w_rw, w_lw) straight from wmm_control (no inlining)."""
    def deriv(t, s):
        v, w = kinematics.body_velocity(s[3], s[4], G)
        ar, al = wheel_accelerations(tau, (s[3], s[4]), G, INERTIA, f_of_t(t))
        return np.array([v * math.cos(s[2]), v * math.sin(s[2]), w, ar, al])
    y = np.array(y, float)
    h = T / n
    t = t0
    for _ in range(n):
        k1 = deriv(t, y)
        k2 = deriv(t + h / 2, y + h / 2 * k1)
        k3 = deriv(t + h / 2, y + h / 2 * k2)
        k4 = deriv(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    return y


def moving_state():
    return PlantState(X=0.1, Y=-0.2, Phi=0.3, w_rw=2.0, w_lw=-1.0)


def test_inner_loop_is_the_platform_model():
    dist = Disturbance('sinusoid', amplitude=(0.02, 0.3), frequency_hz=1.0)
    p = Plant(PlantConfig(disturbance=dist), moving_state())
    tau = (0.4, -0.3)
    p.step_for(0.5, tau, (0.0, 0.0, 0.0))
    sig = DisturbanceSignal(dist)
    ref = reference_rk4([0.1, -0.2, 0.3, 2.0, -1.0], tau, sig, 0.0, 0.5, 500)
    got = np.array([*p.platform_pose, *p.wheel_speeds])
    np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-12)


def test_kinetic_energy_is_conserved_without_torque_and_power_balance_with_it():
    # V-bar is skew-symmetric: d/dt (1/2 eta^T M-bar eta) = eta^T tau
    p = Plant(PlantConfig(), moving_state())
    e0 = p.energy()
    p.step_for(5.0, (0.0, 0.0), (0.0, 0.0, 0.0))
    assert p.energy() == pytest.approx(e0, rel=1e-10)
    assert p.platform_velocity()[1] != pytest.approx(0.0)      # it did turn (Coriolis active)
    p = Plant(PlantConfig(), moving_state())
    tau = (0.2, 0.05)
    work = 0.0
    e0 = p.energy()
    for _ in range(1000):
        a0 = p.wheel_angles
        p.step_for(0.001, tau, (0.0, 0.0, 0.0))
        a1 = p.wheel_angles
        work += tau[0] * (a1[0] - a0[0]) + tau[1] * (a1[1] - a0[1])
    assert p.energy() - e0 == pytest.approx(work, rel=1e-8)


def test_unicycle_kinematics_straight_and_turning():
    p = Plant(PlantConfig(), PlantState(Phi=0.5, w_rw=0.3, w_lw=0.3))
    p.step_for(2.0, (0.0, 0.0), (0.0, 0.0, 0.0))
    v = 0.3 * G.r
    assert p.platform_pose == pytest.approx((2 * v * math.cos(0.5), 2 * v * math.sin(0.5), 0.5), abs=1e-12)
    assert p.wheel_angles == pytest.approx((0.6, 0.6), abs=1e-12)
    # spin in place: w = r (w_rw - w_lw) / 2b; with the mass centre on the axle (d = 0) nothing
    # couples rotation into translation and the centre stays put
    g0 = Geometry(d=0.0)
    p = Plant(PlantConfig(geometry=g0), PlantState(w_rw=1.0, w_lw=-1.0))
    p.step_for(1.0, (0.0, 0.0), (0.0, 0.0, 0.0))
    x, y, phi = p.platform_pose
    assert phi == pytest.approx(g0.r / g0.b, rel=1e-12)
    assert abs(x) < 1e-12 and abs(y) < 1e-12
    # with d > 0 the centripetal term m_c d w^2 pushes the spinning platform forward (Eq. 10 V-bar)
    p = Plant(PlantConfig(), PlantState(w_rw=1.0, w_lw=-1.0))
    p.step_for(1.0, (0.0, 0.0), (0.0, 0.0, 0.0))
    assert p.platform_velocity()[0] > 0.0


def _final(rate):
    # strong excitation so that the truncation error stands well above rounding
    cfg = PlantConfig(physics_rate_hz=rate, max_wheel_torque=5.0,
                      disturbance=Disturbance('sinusoid', (0.5, 5.0), frequency_hz=10.0))
    p = Plant(cfg, moving_state())
    p.step_for(1.0, (3.0, -3.0), (0.0, 0.0, 0.0))
    return np.array([*p.platform_pose, *p.wheel_speeds])


def test_rk4_is_fourth_order():
    ref = _final(32000)
    errs = [np.max(np.abs(_final(r) - ref)) for r in (1000, 2000, 4000)]
    for coarse, fine in zip(errs, errs[1:]):
        assert 10.0 < coarse / fine < 22.0, errs        # 2^4 = 16


def test_physics_is_independent_of_the_control_rate():
    dist = Disturbance('bounded_random', amplitude=(0.01, 0.1), seed=4)

    def schedule(t):          # an input sequence that changes every 20 ms
        k = int(round(t / 0.02 + 1e-9))
        return (0.3 * math.sin(0.7 * k), 0.2 * math.cos(0.4 * k)), (0.1 * math.sin(0.3 * k), -0.05, 0.02)

    finals = []
    for control_hz in (50.0, 100.0, 500.0, 1000.0):
        p = Plant(PlantConfig(disturbance=dist), moving_state())
        period = 1.0 / control_hz
        n = int(round(2.0 * control_hz))
        for k in range(n):
            tau, rates = schedule(math.floor(k * period / 0.02 + 1e-9) * 0.02)
            p.step_for(period, tau, rates)
        assert p.t == pytest.approx(2.0, abs=1e-12)
        finals.append(p.state.as_list())
    for f in finals[1:]:
        np.testing.assert_allclose(f, finals[0], rtol=0, atol=1e-12)


def test_any_control_period_advances_without_drift():
    ref = Plant(PlantConfig(), moving_state())
    ref.step_for(1.0, (0.2, 0.1), (0.01, 0.0, 0.0))
    p = Plant(PlantConfig(), moving_state())
    for _ in range(300):                          # 300 Hz: 3.33 physics steps per period
        p.step_for(1.0 / 300.0, (0.2, 0.1), (0.01, 0.0, 0.0))
    assert p.t == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(p.state.as_list(), ref.state.as_list(), rtol=0, atol=1e-13)


def test_torque_limit_and_joint_stops_and_rate_limit():
    cfg = PlantConfig(max_wheel_torque=0.5, max_joint_rate=1.0)
    p = Plant(cfg, PlantState())
    p.step_for(0.1, (2.0, -3.0), (0.0, -5.0, 0.0))
    assert p.torque_saturated and p.tau_applied == (0.5, -0.5)
    assert p.rate_saturated and p.rate_cmd_applied == (0.0, -1.0, 0.0)
    p.step_for(3.0, (0.0, 0.0), (0.0, -1.0, 0.0))            # th2 runs into its lower stop
    assert p.theta[1] == pytest.approx(cfg.joint_min[1])
    assert p.theta_dot[1] == 0.0
    p.step_for(0.1, (0.0, 0.0), (0.0, 1.0, 0.0))             # and can leave it again
    assert p.theta[1] == pytest.approx(cfg.joint_min[1] + 0.1)


def test_first_order_servo_is_exact():
    T = 0.05
    p = Plant(PlantConfig(servo='lag', servo_time_constant=T), PlantState())
    p.step_for(0.2, (0.0, 0.0), (0.5, 0.0, -0.2))
    decay = math.exp(-0.2 / T)
    assert p.theta_dot == pytest.approx((0.5 * (1 - decay), 0.0, -0.2 * (1 - decay)), abs=1e-12)
    th1 = GOOD_POSTURE[0] + 0.5 * (0.2 - T * (1 - decay))
    assert p.theta[0] == pytest.approx(th1, abs=1e-12)


def test_non_finite_commands_apply_the_safe_zero_and_say_why():
    p = Plant(PlantConfig(), moving_state())
    e0 = p.energy()
    p.step_for(0.01, (float('nan'), 0.1), (0.1, float('inf'), 0.0))
    assert p.tau_applied == (0.0, 0.0) and p.rate_cmd_applied == (0.0, 0.0, 0.0)
    assert 'not finite' in p.input_fault and 'joint rate' in p.input_fault
    assert p.energy() == pytest.approx(e0, rel=1e-9)
    p.step_for(0.01, (0.0, 0.0), (0.0, 0.0, 0.0))
    assert p.input_fault == ''
    p.step_for(0.01, None, 'abc')
    assert p.tau_applied == (0.0, 0.0) and p.input_fault
    for bad in (0.0, -1.0, float('nan'), 'x'):
        with pytest.raises(ValueError, match='duration'):
            p.step_for(bad, (0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match='not finite'):
        Plant(PlantConfig(), PlantState(X=float('nan')))


def test_config_validation_lists_valid_values():
    with pytest.raises(ValueError, match='>= 1000'):
        PlantConfig(physics_rate_hz=500.0)
    with pytest.raises(ValueError, match='valid: ideal, lag'):
        PlantConfig(servo='pid')
    with pytest.raises(ValueError, match='valid: none, constant, sinusoid, bounded_random'):
        Disturbance('gusty')


def test_disturbances_are_bounded_and_deterministic():
    spec = Disturbance('bounded_random', amplitude=(0.01, 0.2), correlation_s=0.3, seed=9)
    ts = np.linspace(0.0, 30.0, 3001)
    a = np.array([DisturbanceSignal(spec)(t) for t in ts])
    sig = DisturbanceSignal(spec)
    b = np.array([sig(t) for t in ts[::-1]])[::-1]            # queried in reverse order
    np.testing.assert_array_equal(a, b)
    assert np.all(np.abs(a[:, 0]) <= 0.01) and np.all(np.abs(a[:, 1]) <= 0.2)
    assert np.std(a[:, 1]) > 0.03                              # it does vary
    c = np.array([DisturbanceSignal(Disturbance('bounded_random', (0.01, 0.2), seed=10))(t) for t in ts])
    assert not np.allclose(a, c)
    assert DisturbanceSignal(Disturbance('constant', (0.1, 0.2)))(3.0) == (0.1, 0.2)
    # a constant f decelerates the body by exactly f (Eq. 11-12): v' = -f_v with tau = 0, eta = 0
    p = Plant(PlantConfig(disturbance=Disturbance('constant', (0.01, 0.0))), PlantState())
    p.step_for(1.0, (0.0, 0.0), (0.0, 0.0, 0.0))
    assert p.platform_velocity()[0] == pytest.approx(-0.01, rel=1e-9)


def test_ground_truth_accessors_are_consistent():
    p = Plant(PlantConfig(), PlantState(X=0.2, Phi=0.4, w_rw=0.5, w_lw=0.2, theta=(0.7, 1.4, -0.6)))
    rates = (0.05, -0.03, 0.02)
    p.step_for(0.001, (0.0, 0.0), rates)                       # theta_dot now = rates
    pose0 = np.array(p.torch_pose())
    vel = np.array(p.torch_velocity())
    p.step_for(0.001, (0.0, 0.0), rates)
    fd = (np.array(p.torch_pose()) - pose0) / 0.001
    np.testing.assert_allclose(fd, vel, atol=2e-5)
    assert p.torch_pose() == pytest.approx(kinematics.torch_world_pose(p.platform_pose, p.theta, G))
    # speed along a straight seam through the torch, heading along +X: the X component
    from wmm_sim.seams import Seam
    s = np.linspace(0.0, 2.0, 101)
    line = Seam('line', s - 1.0 + p.torch_pose()[0], s - 1.0 + p.torch_pose()[0], np.full(101, p.torch_pose()[1]),
                np.zeros(101), np.zeros(101))
    assert p.torch_speed_along_seam(line) == pytest.approx(p.torch_velocity()[0], abs=1e-12)
    assert Plant(PlantConfig()).platform_error() == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    # true E_T through the touch-sensor geometry: the IC of a scenario
    from wmm_sim.scenario import Scenario, initial_state
    from wmm_sim.seams import make_seam
    sc = Scenario(ic='text', seam='s_curve')
    c = Plant(PlantConfig(), initial_state(sc)).true_tracking_error(make_seam('s_curve'), sc.roller_radius)
    assert c.in_contact and (c.e1, c.e2, c.e3) == pytest.approx(sc.initial_error, abs=1e-10)


def test_a_zero_torque_brakes_the_wheels_instead_of_coasting_forever():
    """The frictionless model coasts on a zero torque; the motor board's brake stops the platform (a
    controller holding still, in safe stop or e-stopped). A non-zero torque is applied as it is."""
    w0 = 0.0075 / Geometry().r                      # 7.5 mm/s on both wheels
    coast = Plant(PlantConfig(), PlantState(w_rw=w0, w_lw=w0))        # the paper's model
    brake = Plant(PlantConfig(zero_torque_brake_s=0.05), PlantState(w_rw=w0, w_lw=w0))
    for _ in range(50):                              # 0.5 s at 100 Hz
        coast.step_for(0.01, (0.0, 0.0), (0.0, 0.0, 0.0))
        brake.step_for(0.01, (0.0, 0.0), (0.0, 0.0, 0.0))
    assert coast.platform_velocity()[0] == pytest.approx(0.0075, rel=1e-9)
    assert abs(brake.platform_velocity()[0]) < 0.0075 * 1e-3      # 10 time constants (0.05 s)
    assert brake.tau_applied != (0.0, 0.0) or brake.platform_velocity()[0] == 0.0
    p = Plant(PlantConfig(zero_torque_brake_s=0.05), PlantState(w_rw=w0, w_lw=w0))
    p.step_for(0.01, (0.1, 0.1), (0.0, 0.0, 0.0))
    assert p.tau_applied == (0.1, 0.1)
    with pytest.raises(ValueError, match='zero_torque_brake_s'):
        PlantConfig(zero_torque_brake_s=-1.0)
