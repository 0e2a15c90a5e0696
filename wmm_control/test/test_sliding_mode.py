"""Sliding-mode platform controller (Eq. 34-47 corrected) and the whole decentralised loop (Fig. 8)
on the platform model: psi hysteresis, sat, surfaces, reaching/staying in the boundary layer under a
bounded disturbance, Lyapunov decrease, torque limits, the e5 linearisation, production targets.

The closed loop here is a small in-process one (exact kinematics, RK4 wheel-space dynamics from
platform_model, quantised touch sensor/encoders); wmm_sim.closed_loop is the full one.
"""
import dataclasses
import math
import random
import time
from dataclasses import dataclass, field

import pytest

from wmm_control.errors import tracking_error
from wmm_control.estimation import PlatformMotionEstimator
from wmm_control.kinematics import body_velocity, torch_world_pose, torch_world_velocity
from wmm_control.manipulator_controller import ManipulatorController
from wmm_control.params import GOOD_POSTURE, load_profile
from wmm_control.platform_model import wheel_accelerations
from wmm_control.sliding_mode import PlatformController, Psi, sampled_layer, sat, surfaces

MM = 1e-3
DEG = math.pi / 180
PAPER = load_profile('paper')
PROD = load_profile('production')


# --- Eq. 35, 47, 34 ---------------------------------------------------------------------------------
def test_psi_switches_and_holds_exactly_as_eq35():
    eps = 0.05
    psi = Psi(eps)
    assert psi.value == 0.0
    seq = [(0.2, 0.0), (0.09, 0.0), (0.0500001, 0.0), (0.05, 1.0), (0.07, 1.0), (-0.0999999, 1.0),
           (-0.1, 0.0), (0.06, 0.0), (-0.05, 1.0), (0.0, 1.0), (0.1000001, 0.0), (0.01, 1.0)]
    for e6, want in seq:
        assert psi.update(e6) == want, (e6, want)
        assert psi.value == want
    psi.reset()
    assert psi.value == 0.0 and psi(0.075) == 0.0
    assert Psi(eps, initial=1.0)(0.075) == 1.0
    with pytest.raises(ValueError):
        Psi(0.0)
    with pytest.raises(ValueError):
        Psi(0.1, initial=0.5)


def test_sat_is_eq47_and_continuous_at_the_layer():
    d = 0.002
    assert sat(0.0, d) == 0.0
    assert sat(0.001, d) == pytest.approx(0.5)
    assert sat(-0.001, d) == pytest.approx(-0.5)
    assert sat(0.5, d) == 1.0 and sat(-0.5, d) == -1.0
    for edge in (d, -d):
        for h in (1e-9, 1e-12):
            assert sat(edge + h, d) == pytest.approx(sat(edge - h, d), abs=1e-6)
        assert abs(sat(edge, d)) == 1.0
    rng = random.Random(0)
    for _ in range(1000):
        x = rng.uniform(-0.01, 0.01)
        assert -1.0 <= sat(x, d) <= 1.0 and sat(-x, d) == -sat(x, d)


def test_surfaces_eq34():
    s1, s2 = surfaces(0.01, 0.002, 0.03, -0.004, 0.02, 1.0, 2.0, 3.0, 150.0)
    assert s1 == pytest.approx(-0.004 + 2.0 * 0.01)
    assert s2 == pytest.approx(0.02 + 150.0 * 0.03 + 3.0 * 0.002)
    assert surfaces(0.01, 0.002, 0.03, -0.004, 0.02, 0.0, 2.0, 3.0, 150.0)[1] == pytest.approx(0.02 + 4.5)


def test_controller_reports_errors_surfaces_and_limits_torque():
    p = PROD
    pc = PlatformController(p)
    th = (GOOD_POSTURE[0] + 0.1, GOOD_POSTURE[1] - 0.2, GOOD_POSTURE[2] + 0.05)
    thd = (0.01, -0.02, 0.005)
    cmd = pc.step(th, thd, 0.0075, 0.001, 0.01)
    from wmm_control.errors import platform_error, platform_error_rates
    assert (cmd.e4, cmd.e5, cmd.e6) == pytest.approx(platform_error(th, p.geometry))
    assert (cmd.e4_dot, cmd.e5_dot, cmd.e6_dot) == pytest.approx(platform_error_rates(th, thd, p.geometry))
    assert (cmd.s1, cmd.s2) == pytest.approx(surfaces(cmd.e4, cmd.e5, cmd.e6, cmd.e4_dot, cmd.e6_dot,
                                                      cmd.psi, p.platform.k4, p.platform.k5, p.platform.k6))
    # a tiny torque limit: scaled uniformly, flagged, finite
    tiny = dataclasses.replace(p, limits=dataclasses.replace(p.limits, max_wheel_torque=1e-3))
    big = PlatformController(p).step(th, (1.0, -1.0, 0.5), 0.2, 0.5, 0.01)
    lim = PlatformController(tiny).step(th, (1.0, -1.0, 0.5), 0.2, 0.5, 0.01)
    assert lim.saturated and not big.saturated
    assert max(abs(lim.tau_rw), abs(lim.tau_lw)) == pytest.approx(1e-3)
    assert lim.tau_rw / lim.tau_lw == pytest.approx(big.tau_rw / big.tau_lw)


@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_platform_controller_refuses_non_finite(bad):
    pc = PlatformController(PROD)
    with pytest.raises(ValueError, match='non-finite'):
        pc.step((bad, 1.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.01)
    with pytest.raises(ValueError, match='non-finite'):
        pc.step(GOOD_POSTURE, (0.0, bad, 0.0), 0.0, 0.0, 0.01)
    with pytest.raises(ValueError, match='non-finite'):
        pc.step(GOOD_POSTURE, (0.0, 0.0, 0.0), 0.0, bad, 0.01)


def test_input_matrix_inversion_gives_commanded_surface_rates():
    """With the torch moving along its heading at constant speed (the G model's assumption) the
    commanded (v', w') makes s' = -(Q + gamma) sat(s / delta) exactly: check by finite differences on
    the exact kinematics (torch world motion prescribed, platform integrated with the command)."""
    p = PROD
    g = p.geometry
    rng = random.Random(3)
    for _ in range(40):
        pc = PlatformController(p)
        pc.psi.value = float(rng.random() < 0.5)
        P0 = (0.0, 0.0, rng.uniform(-1, 1))
        th0 = tuple(x + rng.uniform(-0.1, 0.1) for x in GOOD_POSTURE)
        v0, w0 = rng.uniform(0, 0.01), rng.uniform(-0.05, 0.05)
        E0 = torch_world_pose(P0, th0, g)
        vE, wE = rng.uniform(0.005, 0.01), rng.uniform(-0.05, 0.05)   # torch: unicycle arc

        def world(t, acc):
            # platform with constant acceleration (v', w'): integrate finely
            n = 200
            h = t / n if t else 0.0
            X, Y, Ph, v, w = P0[0], P0[1], P0[2], v0, w0
            for _ in range(n):
                Ph_m = Ph + 0.5 * h * (w + 0.5 * h * acc[1])
                v_m = v + 0.5 * h * acc[0]
                X += h * v_m * math.cos(Ph_m); Y += h * v_m * math.sin(Ph_m)
                Ph += h * (w + 0.5 * h * acc[1]); v += h * acc[0]; w += h * acc[1]
            phiE = E0[2] + wE * t
            if abs(wE) > 1e-12:
                XE = E0[0] + vE / wE * (math.sin(phiE) - math.sin(E0[2]))
                YE = E0[1] - vE / wE * (math.cos(phiE) - math.cos(E0[2]))
            else:
                XE, YE = E0[0] + vE * t * math.cos(phiE), E0[1] + vE * t * math.sin(phiE)
            # torch pose in the platform frame -> (e4, e5, e6)
            c, s = math.cos(Ph), math.sin(Ph)
            dx, dy = XE - X, YE - Y
            return (c * dx + s * dy - g.x_M, -s * dx + c * dy - g.D, phiE - Ph), (v, w)

        # joint rates that realise this torch motion at t = 0 (platform frame, Eq. 17 inverted)
        from wmm_control.kinematics import arm_forward, arm_jacobian
        xE, yE, phi = arm_forward(th0, g)
        vx = vE * math.cos(phi) - v0 + w0 * yE
        vy = vE * math.sin(phi) - w0 * xE
        om = wE - w0
        J = arm_jacobian(th0, g)
        import numpy as np
        thd = tuple(np.linalg.solve(np.array(J), np.array([vx, vy, om])))
        cmd = pc.step(th0, thd, v0, w0, 0.01)
        acc = cmd.acc_cmd
        k4, k5, k6 = p.platform.k4, p.platform.k5, p.platform.k6

        def s_at(t):
            h = 1e-4
            (a4, a5, a6), _ = world(t, acc)
            (b4, b5, b6), _ = world(t + h, acc)
            (c4, c5, c6), _ = world(t - h, acc)
            d4, d6 = (b4 - c4) / (2 * h), (b6 - c6) / (2 * h)
            return surfaces(a4, a5, a6, d4, d6, cmd.psi, k4, k5, k6)

        s0 = s_at(0.0)
        assert s0 == pytest.approx((cmd.s1, cmd.s2), abs=1e-7)
        hh = 1e-3
        sp, sm = s_at(hh), s_at(-hh)
        rate = [(a - b) / (2 * hh) for a, b in zip(sp, sm)]
        Kc = (p.platform.Q1 + p.platform.gamma1, p.platform.Q2 + p.platform.gamma2)
        want = [-Kc[0] * sat(cmd.s1, p.platform.delta1), -Kc[1] * sat(cmd.s2, p.platform.delta2)]
        assert rate == pytest.approx(want, rel=1e-3, abs=2e-6)


# --- the small closed loop --------------------------------------------------------------------------
class ArcSeam:
    """Straight run of length `straight`, then a left arc of radius R (R=None: straight)."""

    def __init__(self, pose0, straight=0.2, R=1.0):
        self.p0, self.straight, self.R = pose0, straight, R

    def pose(self, s):
        x0, y0, h0 = self.p0
        if self.R is None or s <= self.straight:
            return (x0 + s * math.cos(h0), y0 + s * math.sin(h0), h0)
        xs, ys = x0 + self.straight * math.cos(h0), y0 + self.straight * math.sin(h0)
        h = h0 + (s - self.straight) / self.R
        cx, cy = xs - self.R * math.sin(h0), ys + self.R * math.cos(h0)
        return (cx + self.R * math.sin(h), cy - self.R * math.cos(h), h)

    def rate(self, s, v):
        return 0.0 if (self.R is None or s <= self.straight) else v / self.R


@dataclass
class Run:
    t: list = field(default_factory=list)
    e: list = field(default_factory=list)      # true E_T (Eq. 18 from the poses)
    emb: list = field(default_factory=list)    # (e4, e5, e6)
    s: list = field(default_factory=list)      # (s1, s2, psi)
    speed: list = field(default_factory=list)  # torch speed |V_E| [m/s]
    theta: list = field(default_factory=list)
    sat_tau: int = 0
    sat_joint: int = 0

    def t_conv(self, e12=0.5 * MM, e3=1.0 * DEG):
        """Last time E_T was outside (|e1|, |e2| <= 0.5 mm, |e3| <= 1 deg)."""
        last = 0.0
        for t, (a, b, c) in zip(self.t, self.e):
            if abs(a) > e12 or abs(b) > e12 or abs(c) > e3:
                last = t
        return last

    def speed_dev(self, after=5.0, avg_s=0.5):
        """max |torch speed - v_R| after `after` s, speed averaged over avg_s (a weld-bead length)."""
        dt = self.t[1] - self.t[0]
        n = max(1, int(round(avg_s / dt)))
        sp = [v for t, v in zip(self.t, self.speed) if t >= after]
        return max(abs(sum(sp[i:i + n]) / n - 0.0075) for i in range(0, len(sp) - n, max(1, n // 5)))

    def max_abs(self, series, idx, after=0.0):
        return max(abs(x[idx]) for t, x in zip(self.t, series) if t >= after)

    def joint_dev(self):
        return max(abs(th[i] - GOOD_POSTURE[i]) for th in self.theta for i in range(3))


def closed_loop(profile, rate_hz=100.0, T=20.0, ic=(4 * MM, 6 * MM, -15 * DEG), theta0=GOOD_POSTURE,
                ticks_per_rev=4096, dist=None, quantised=True, seam_R=1.0, straight=0.2, v0=0.0,
                seed=0, phys_hz=1000.0):
    """Fig. 8 loop: the manipulator gets (v_P, w_P) of the previous step, the platform controller the
    previous joint-rate command; zero-order hold; RK4 wheel-space dynamics with disturbance f(t)."""
    rng = random.Random(seed)
    g, inertia, v_R = profile.geometry, profile.inertia, profile.v_R
    dt = 1.0 / rate_hz
    n_sub = max(1, int(round(dt * phys_hz)))
    h = dt / n_sub
    P, theta = [0.0, 0.0, 0.0], list(theta0)
    XE, YE, PhiE = torch_world_pose(P, theta, g)
    e1, e2, e3 = ic
    c, s = math.cos(PhiE), math.sin(PhiE)
    seam = ArcSeam((XE + c * e1 - s * e2, YE + s * e1 + c * e2, PhiE + e3), straight, seam_R)
    eta, ang = [v0 / g.r, v0 / g.r], [0.0, 0.0]
    man, plat = ManipulatorController(profile), PlatformController(profile)
    est = PlatformMotionEstimator.from_profile(profile)
    qa, ql = math.radians(120.0) / 4095, 0.050 / 4095          # touch-sensor pot quanta
    thd_prev, vw_prev, tau = (0.0, 0.0, 0.0), (0.0, 0.0), (0.0, 0.0)
    fdist = dist or (lambda t: (0.0, 0.0))
    out = Run()
    t = 0.0
    steps = int(round(T / dt))

    def fdyn(y, tt):
        wr, wl = y[3], y[4]
        v, w = 0.5 * g.r * (wr + wl), 0.5 * g.r * (wr - wl) / g.b
        a = wheel_accelerations(tau, (wr, wl), g, inertia, fdist(tt))
        return (v * math.cos(y[2]), v * math.sin(y[2]), w, a[0], a[1], wr, wl)

    for k in range(steps + 1):
        sR = v_R * t
        e = tracking_error(seam.pose(sR), torch_world_pose(P, theta, g))
        if quantised:
            em = (round(e[0] / ql + rng.gauss(0, 0.5)) * ql, round(e[1] / ql + rng.gauss(0, 0.5)) * ql,
                  round(e[2] / qa + rng.gauss(0, 0.5)) * qa)
            ticks = [math.floor(a / (2 * math.pi) * ticks_per_rev) for a in ang]
            vw = est.update(ticks[0], ticks[1], ticks_per_rev, t)
        else:
            em, vw = e, body_velocity(eta[0], eta[1], g)
        cm = man.step(em, theta, vw_prev[0], vw_prev[1], dt)
        cp = plat.step(theta, thd_prev, vw[0], vw[1], dt)
        thd_prev, vw_prev, tau = cm.theta_dot, vw, (cp.tau_rw, cp.tau_lw)
        est.set_torque(*tau)
        out.sat_tau += cp.saturated
        out.sat_joint += cm.saturated
        vP, wP = body_velocity(eta[0], eta[1], g)
        VE = torch_world_velocity(P, vP, wP, theta, cm.theta_dot, g)
        out.t.append(t); out.e.append(e); out.emb.append((cp.e4, cp.e5, cp.e6))
        out.s.append((cp.s1, cp.s2, cp.psi)); out.speed.append(math.hypot(VE[0], VE[1]))
        out.theta.append(tuple(theta))
        if k == steps:
            break
        thd = cm.theta_dot
        for _ in range(n_sub):
            y = P + eta + ang
            k1 = fdyn(y, t)
            k2 = fdyn([a + 0.5 * h * b for a, b in zip(y, k1)], t + 0.5 * h)
            k3 = fdyn([a + 0.5 * h * b for a, b in zip(y, k2)], t + 0.5 * h)
            k4 = fdyn([a + h * b for a, b in zip(y, k3)], t + h)
            y = [a + h / 6 * (p1 + 2 * p2 + 2 * p3 + p4) for a, p1, p2, p3, p4 in zip(y, k1, k2, k3, k4)]
            P, eta, ang = y[0:3], y[3:5], y[5:7]
            theta = [a + h * b for a, b in zip(theta, thd)]
            t += h
    return out


def test_surfaces_reach_the_boundary_layer_and_stay_under_bounded_disturbance():
    """Eq. 44-45 with the boundary layer: torch on the seam (E_T = 0), arm off the good posture,
    platform at rest, a disturbance with |(B_s f)_i| <= gamma_i. Each V_i = s_i^2/2 decreases whenever
    |s_i| > delta_i; both surfaces enter the layer and stay (a psi switch moves s2 by k5 e5: the
    claims hold between switches)."""
    p = PROD
    pg = p.platform
    dist = lambda t: (0.004 * math.sin(1.3 * t), 0.02 * math.cos(0.7 * t))   # |f_v|+(D+e5)|f_w| < gamma1
    th0 = (GOOD_POSTURE[0] + 0.03, GOOD_POSTURE[1] - 0.03, GOOD_POSTURE[2] + 0.03)
    r = closed_loop(p, rate_hz=1000.0, T=12.0, ic=(0.0, 0.0, 0.0), theta0=th0, quantised=False,
                    dist=dist, seam_R=None)
    delta = (pg.delta1, pg.delta2)
    s = r.s
    assert abs(s[2][0]) > delta[0] and abs(s[2][1]) > 2 * delta[1]   # starts outside the layer
    switches = [k for k in range(1, len(s)) if s[k][2] != s[k - 1][2]]
    assert len(switches) <= 2
    bounds = [2] + switches + [len(s)]
    for i in (0, 1):
        reached = False
        for a, b in zip(bounds[:-1], bounds[1:]):
            inside = [k for k in range(a, b) if abs(s[k][i]) <= delta[i]]
            if not inside:
                continue
            reached = True
            for k in range(inside[0], b):
                assert abs(s[k][i]) <= delta[i] * 1.02, (i, r.t[k], s[k])
            for k in range(a, b - 1):
                if abs(s[k][i]) > delta[i]:
                    assert s[k + 1][i] ** 2 < s[k][i] ** 2, (i, r.t[k], s[k], s[k + 1])
        assert reached, f's{i + 1} never reached the boundary layer'
        first = next(k for k in range(2, len(s)) if abs(s[k][i]) <= delta[i])
        assert r.t[first] < 3.0
    assert abs(s[-1][0]) <= delta[0] and abs(s[-1][1]) <= delta[1]
    assert r.sat_tau == 0
    assert r.max_abs(r.e, 1, after=1.0) < 0.1 * MM       # the arm kept the torch on the seam meanwhile


def test_e5_decays_at_the_slow_root_of_the_linearisation():
    """On s2 = 0 with psi = 1: e5'' + k6 e5' + v k5 e5 = 0. Slow root (-k6 + sqrt(k6^2 - 4 v k5))/2;
    for the paper's k6 = 150 it is ~ -v k5/k6 (minutes), for production ~ -0.17 1/s."""
    p = PROD
    k5, k6, v = p.platform.k5, p.platform.k6, p.v_R
    slow = (-k6 + math.sqrt(k6 * k6 - 4 * v * k5)) / 2
    r = closed_loop(p, rate_hz=200.0, T=30.0, quantised=False, seam_R=None)
    e5 = {round(t, 3): m[1] for t, m in zip(r.t, r.emb)}
    assert all(ps == 1.0 for t, (_, _, ps) in zip(r.t, r.s) if t > 8.0)
    rate = math.log(abs(e5[25.0]) / abs(e5[15.0])) / 10.0
    assert rate == pytest.approx(slow, rel=0.1)
    pk5, pk6 = PAPER.platform.k5, PAPER.platform.k6
    paper_slow = (-pk6 + math.sqrt(pk6 * pk6 - 4 * v * pk5)) / 2
    assert -1.0 / paper_slow > 300.0       # the paper's k6 = 150: e5 time constant of minutes


@pytest.mark.parametrize('rate', [50.0, 1000.0])
def test_production_targets_with_quantised_sensors(rate):
    """Table 2 IC from rest, straight + R = 1 m arc, quantised touch sensor (12 bit) and encoders
    (4096/rev): E_T converged within 3 s, torch speed 7.5 +/- 0.5 mm/s (0.5 s average, after 5 s),
    e5 < 0.5 mm by 60 s, no joint more than 10 deg from the good posture."""
    r = closed_loop(PROD, rate_hz=rate, T=62.0)
    tc = r.t_conv()
    sd = r.speed_dev(after=5.0)
    e5 = r.max_abs(r.emb, 1, after=60.0)
    jd = math.degrees(r.joint_dev())
    print(f'\nproduction @ {rate:g} Hz: t_conv {tc:.2f} s, speed dev {sd * 1e3:.3f} mm/s, '
          f'|e5|(>=60 s) {e5 * 1e3:.3f} mm, joint dev {jd:.2f} deg, sat {r.sat_tau}/{r.sat_joint}')
    assert tc <= 3.0
    assert sd <= 0.5 * MM
    assert e5 < 0.5 * MM
    assert jd <= 10.0


def test_paper_profile_converges_at_1khz():
    """Table 1 gains as printed work at a fast control rate (slower: k = 0.5 1/s)."""
    r = closed_loop(PAPER, rate_hz=1000.0, T=10.0, quantised=False)
    assert r.t_conv() < 8.0
    assert all(math.isfinite(x) for m in r.emb for x in m)


def test_benchmark_platform_step_time():
    """Benchmark (prints, no assertion on time): microseconds per platform-controller step."""
    pc = PlatformController(PROD)
    th, thd = (0.8, 1.5, -0.7), (0.01, -0.02, 0.005)
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        pc.step(th, thd, 0.0075, 0.001, 0.01)
    us = (time.perf_counter() - t0) / n * 1e6
    print(f'\nPlatformController.step: {us:.2f} us/step')
    assert us > 0


@pytest.mark.parametrize('theta, thd', [((0.1, 0.2), (0.0, 0.0, 0.0)), (GOOD_POSTURE, None),
                                        (GOOD_POSTURE, (0.0, '1', 0.0))])
def test_platform_malformed_input_is_a_clear_value_error(theta, thd):
    with pytest.raises(ValueError, match='3 finite numbers'):
        PlatformController(PROD).step(theta, thd, 0.0, 0.0, 0.01)


def test_torques_are_eq13_computed_torque_of_the_commanded_acceleration():
    from wmm_control.kinematics import wheel_speeds
    from wmm_control.platform_model import computed_torque
    rng = random.Random(5)
    for _ in range(100):
        th = tuple(x + rng.uniform(-0.2, 0.2) for x in GOOD_POSTURE)
        thd = tuple(rng.uniform(-0.05, 0.05) for _ in range(3))
        v, w = rng.uniform(-0.02, 0.02), rng.uniform(-0.2, 0.2)
        cmd = PlatformController(PROD).step(th, thd, v, w, 0.01)
        assert not cmd.saturated
        want = computed_torque(cmd.acc_cmd, wheel_speeds(v, w, PROD.geometry), PROD.geometry, PROD.inertia)
        assert (cmd.tau_rw, cmd.tau_lw) == pytest.approx(want, rel=1e-12, abs=1e-15)


# --- sampled implementation: the boundary layer and the arm's lagged feedback ------------------------
def test_sampled_layer_keeps_the_paper_layer_at_1khz_and_widens_it_at_100hz():
    """Inside the layer the channel's rate obeys x+ = (1 - (k + K/delta) T) x: the layer the law uses
    keeps (k + K/delta) T < 2 (half the margin left by k T), and is the profile's where that holds."""
    p = PAPER.platform
    K2 = p.Q2 + p.gamma2
    assert sampled_layer(p.delta2, K2, p.k6, 1e-3) == p.delta2            # 1 kHz: the paper's layer
    d = sampled_layer(p.delta2, K2, p.k6, 1e-2)                            # 100 Hz: k6 T = 1.5
    assert d == pytest.approx(2 * K2 * 1e-2 / (2 - 1.5))
    assert abs(1 - (p.k6 + K2 / d) * 1e-2) < 1                              # the layer's dynamics stable
    assert abs(1 - (p.k6 + K2 / p.delta2) * 1e-2) > 1                       # the printed one is not
    assert sampled_layer(p.delta2, K2, p.k6, 2e-2) == p.delta2             # 50 Hz: k6 T = 3, no layer helps
    q = PROD.platform
    for T in (1e-3, 1e-2, 2e-2):                                            # production: its own layer
        assert sampled_layer(q.delta1, q.Q1 + q.gamma1, q.k4, T) == q.delta1
        assert sampled_layer(q.delta2, q.Q2 + q.gamma2, q.k6, T) == q.delta2


def test_arm_feedback_lag_puts_the_current_platform_motion_into_e_mb_rate():
    """The arm's joint rates compensate the platform motion of arm_feedback_lag steps back; E_mb' is
    corrected by the change of the platform's motion at the torch since: exactly
    e4' += dw (e5 + D) - dv, e5' -= dw (e4 + x_M), e6' -= dw; with lag 0 E_mb' = J th' as fed back."""
    theta = (0.8, 1.5, -0.7)
    td = (0.01, -0.02, 0.015)
    motions = [(0.0075, 0.001), (0.009, -0.004), (0.004, 0.006), (0.006, 0.002)]
    lagged = PlatformController(PAPER)
    plain = PlatformController(dataclasses.replace(PAPER, platform=dataclasses.replace(PAPER.platform,
                                                                                          arm_feedback_lag=0)))
    g = PAPER.geometry
    for k, (v, w) in enumerate(motions):
        a = lagged.step(theta, td, v, w, 0.01)
        b = plain.step(theta, td, v, w, 0.01)
        v_n, w_n = motions[max(0, k - 2)]
        dv, dw = v - v_n, w - w_n
        assert a.e4_dot == pytest.approx(b.e4_dot + dw * (b.e5 + g.D) - dv, abs=1e-15)
        assert a.e5_dot == pytest.approx(b.e5_dot - dw * (b.e4 + g.x_M), abs=1e-15)
        assert a.e6_dot == pytest.approx(b.e6_dot - dw, abs=1e-15)
    lagged.reset()                                   # a reset forgets the motion history
    a = lagged.step(theta, td, 0.001, 0.0, 0.01)
    b = plain.step(theta, td, 0.001, 0.0, 0.01)
    assert (a.e4_dot, a.e5_dot, a.e6_dot) == (b.e4_dot, b.e5_dot, b.e6_dot)
