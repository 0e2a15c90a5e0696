"""A whole weld cycle in the sim graph through the Weld action (issue 13): ``make sim --cycle weld``.

The weld supervisor runs in the lockstep graph as a participant (trigger synced): the sim holds at
t_1 until the goal executes, waits each step for the supervisor's WeldCommand and CycleCommand, and
ends when the cycle is done. Checked on the recorded series (one row per lockstep step):
every phase in order, the controllers idle before the goal, the arc established only on the acquired
seam and only in the arc phases, v_R ramped (no step), the stop with crater fill, result COMPLETED
with the distance; and the same run composed and in processes is the same sample for sample.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from wmm_control.weld_cycle import ARC_PHASES, PHASES
from wmm_sim.sim_core import load_series

pytestmark = pytest.mark.graph

LENGTH = 0.03      # [m]: 4 s of travel at 7.5 mm/s, after about 5 s of acquire and flows


def _run(tmp_path, *extra, length=LENGTH, duration=40, code=(0,)):
    """make sim's weld; ``code``: the exit statuses the test accepts (run_sim.verdict)."""
    env = dict(os.environ, WMM_SIM_STARTUP_TIMEOUT_S='60')
    # --no-plots: no check here reads them (the main job's test does), ~5 s of matplotlib a run
    cap = ['--duration', str(duration)] if duration else []
    proc = subprocess.run([sys.executable, '-m', 'wmm_sim.run_sim', '--cycle', 'weld', '--length', str(length),
                           *cap, '--out', str(tmp_path), '--no-plots', *extra],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode in code, proc.stdout[-4000:] + proc.stderr[-4000:]
    run = (tmp_path / 'latest').resolve()
    assert not (run / 'plots').exists() and 'plots:' not in proc.stdout      # --no-plots
    return proc, json.loads((run / 'metrics.json').read_text()), load_series(run / 'series.npz')


def _phase(series, name):
    return np.asarray(series['phase_index']) == PHASES.index(name)


def test_a_lockstep_weld_cycle_through_the_action(tmp_path):
    proc, metrics, s = _run(tmp_path / 'composed')
    weld = metrics['weld']
    assert weld['outcome'] == 'COMPLETED', weld
    assert weld['distance_m'] == pytest.approx(LENGTH, abs=1e-3)
    # every phase, in order, each once ('checks' runs in the goal callback: a failing check rejects the
    # goal, so it never is a step of its own)
    idx = np.asarray(s['phase_index'])
    seen = [PHASES[int(i)] for k, i in enumerate(idx) if i >= 0 and (k == 0 or i != idx[k - 1])]
    stepped = [p for p in PHASES if p not in ('checks', 'arc_recovery')]   # no arc lost in this weld
    assert seen == stepped, seen
    assert list(weld['phases']) == stepped
    # before the goal (idle, checks) the controllers hold everything still
    before = _phase(s, 'idle') | _phase(s, 'checks')
    assert before.any() and not np.asarray(s['cycle_enable'])[before].any()
    assert np.all(np.asarray(s['th1_dot'])[before] == 0) and np.all(np.asarray(s['tau_rw'])[before] == 0)
    # the arc: established only in the arc phases, struck on the acquired seam, never moving with it off
    arc = np.asarray(s['arc_established'], bool)
    in_arc_phase = np.isin(idx, [PHASES.index(p) for p in ARC_PHASES])
    assert arc.any() and not (arc & ~in_arc_phase).any()
    first = int(np.flatnonzero(arc)[0])
    assert abs(s['e2_true'][first]) <= 0.5e-3 and abs(s['e1_true'][first]) <= 0.5e-3
    travel = _phase(s, 'travel')
    assert arc[travel].all(), 'the motors moved with the arc off during travel'
    # v_R: ramped from 0 (bounded steps), 0 outside travel/ramp_down, 0 in crater fill
    v_r = np.asarray(s['v_r'])
    assert v_r.max() == pytest.approx(0.0075, rel=1e-6)
    dt = float(np.median(np.diff(s['t'])))
    assert np.max(np.abs(np.diff(v_r))) / dt <= 0.02 + 1e-9       # the schedules' accelerations
    assert np.all(v_r[_phase(s, 'crater_fill')] == 0) and np.all(v_r[~(travel | _phase(s, 'ramp_down'))] == 0)
    assert weld['arc_on_s'] > 0 and weld['arc_off_at_m'] > weld['arc_on_at_m']
    rows = {r['claim']: r for r in metrics['claims'] if r['kind'] == 'cycle'}
    assert rows['weld outcome']['pass'] and rows['phases in order']['pass']
    assert 'weld COMPLETED' in proc.stdout
    # sim time stood still at t_1 until the goal executed: that wait is in the wall time, and the stepping
    # real-time factor leaves it out (both in the stats and on the last line)
    st = metrics['sim_stats']
    assert 0 < st['held_wall_s'] < st['wall_time_s'], st
    assert st['stepping_real_time_factor'] == pytest.approx(
        st['sim_time_s'] / (st['wall_time_s'] - st['held_wall_s'])) and st['stepping_real_time_factor'] > st['real_time_factor']
    assert f"{st['held_wall_s']:.1f} s of it held for the weld goal" in proc.stdout

    # the same run, one process per node: the same series, sample for sample
    _, metrics2, s2 = _run(tmp_path / 'processes', '--processes')
    assert metrics2['weld']['outcome'] == 'COMPLETED'
    for k in ('t', 'e1_true', 'e2_true', 'th1_dot', 'tau_rw', 'v_r', 'phase_index', 'arc_established'):
        assert np.array_equal(np.asarray(s[k]), np.asarray(s2[k])), k


def test_before_a_goal_the_running_graph_moves_nothing_and_strikes_no_arc(ros_graph, ros_node):
    """The real-time sim graph with the weld supervisor, up for 10 s of sim time without a goal: the
    controllers hold everything at zero, the plant does not move, and no WeldCommand asks for gas or arc."""
    from nav_msgs.msg import Odometry
    from wmm_control import topics
    from wmm_msgs.msg import JointVelocityCommand, WeldCommand, WheelTorqueCommand
    from wmm_sim import graph as G
    from wmm_test_support.graph_probe import wait_until
    specs = G.sim_graph(G.SimOptions(cycle='weld', realtime=True, duration_s=60.0))
    weld = ros_node.collect(topics.WELD_COMMAND, WeldCommand)
    torque = ros_node.collect(topics.BASE_WHEEL_TORQUE_CMD, WheelTorqueCommand)
    arm = ros_node.collect(topics.ARM_JOINT_VELOCITY_CMD, JointVelocityCommand)
    truth = ros_node.collect(topics.SIM_GROUND_TRUTH, Odometry)
    for s in specs:
        ros_graph.start_spec(s)
    ros_node.wait_for_messages(topics.SIM_GROUND_TRUTH, 1, timeout=60, graph=ros_graph)

    def stamp(m):
        return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    wait_until(lambda: truth and stamp(truth[-1]) >= 10.0 and torque and stamp(torque[-1]) >= 10.0, 60,
               ros_node.spin, '10 s of sim time with the whole graph up', on_timeout=ros_graph.report)
    assert len(weld) > 100 and not any(m.gas_on or m.arc_on for m in weld)
    bad = [(stamp(m), m.right_torque, m.left_torque) for m in torque if m.right_torque != 0 or m.left_torque != 0]
    assert len(torque) > 100 and not bad, bad[:5]
    assert len(arm) > 100 and all(not any(m.velocity) for m in arm)
    # (whether a step is 'idle' or a safe stop depends on the load here: in real time on two cores an
    # input can go stale for a period; either way the command is zero. The lockstep test of the operator
    # client below checks the idle status.)
    p0, p1 = truth[0].pose.pose.position, truth[-1].pose.pose.position
    assert (p0.x, p0.y) == (p1.x, p1.y), 'the platform moved before a goal'
    ros_graph.assert_alive()


def test_hil_welds_through_the_weld_driver_and_its_emulated_board(tmp_path):
    """--hil --cycle weld: the five drivers against emulated boards, the real weld_driver switching
    the emulated weld board's relays (board_emulators), in real time: COMPLETED with the arc seen
    established on the board, and the run ends with the cycle. At 50 Hz: eleven Python processes in
    real time need ~164 % of this 2-core machine during a 100 Hz weld (bench_hil: 189 % before the
    supervisor and the recorder drained their inputs directly), and on a saturated machine a sensor
    stream paused past its 0.3 s timeout; at 50 Hz they need ~99 %. The path under test (boards, frames,
    drivers, the weld driver's relays) is the same at either rate."""
    # the path under test is the weld driver's and its board's: the weld COMPLETES (asserted below); at
    # 50 Hz in real time a row of the results table may miss its target (exit 3, the verdict's business)
    from wmm_sim.run_sim import EXIT_OK, EXIT_TARGET_MISSED
    proc, metrics, s = _run(tmp_path, '--hil', '--rate', '50', code=(EXIT_OK, EXIT_TARGET_MISSED))
    weld = metrics['weld']
    assert weld['outcome'] == 'COMPLETED', (weld, proc.stdout[-3000:])
    arc = np.asarray(s['arc_established'], bool)
    assert arc.any() and weld['arc_on_s'] > 0
    travel = _phase(s, 'travel')
    assert travel.any() and arc[travel].mean() > 0.9      # real time: a row may see the state a period late
    idx = np.asarray(s['phase_index'])
    assert idx[-1] == PHASES.index('done'), 'the run did not end with the cycle'
    assert metrics['sim_time_s'] < 30, 'the run went on after the weld was done'


def test_the_weld_stops_at_the_seams_end_with_crater_fill(tmp_path):
    """A goal to the seam's end (length 0) on the shortest seam, at 20 mm/s: the roller reaching the end
    is detected as the seam's end (not a lost contact), travel stops, the crater is filled, COMPLETED.
    At 20 mm/s the default procedure's heat input window (0.30-0.45 kJ/mm) is missed (Q 0.14): the weld
    record is FLAGGED for it, the one target missed (exit 3)."""
    from wmm_sim import graph as G
    proc, metrics, s = _run(tmp_path, '--seam', 'arc_0p5m', '--speed', '20mm/s', length=0, duration=200, code=(3,))
    missed = [r for r in metrics['claims'] if not r['pass'] and r.get('result') != 'n/a']
    assert [r['key'] for r in missed] == ['weld_record'] and 'heat_input' in missed[0]['measured'], missed
    weld = metrics['weld']
    assert weld['outcome'] == 'COMPLETED' and 'seam end' in weld['reason'], weld
    expected = G.seam_length_from_start(G.SimOptions(seam='arc_0p5m'))
    assert weld['distance_m'] == pytest.approx(expected, abs=0.01)
    fill = _phase(s, 'crater_fill')
    assert fill.any() and np.asarray(s['arc_established'], bool)[fill].any()
    assert np.all(np.asarray(s['v_r'])[fill] == 0)
    assert metrics['converge_time_s'] is not None       # measured up to the end of travel


def test_the_main_job_welds_and_meets_every_target(tmp_path):
    """`make sim` with no options (the README's main job): one Weld goal through the action, COMPLETED,
    and every row of its results table passes: the paper's claims and the production targets measured
    as the cycle runs (convergence in acquire, speed at the goal's speed, E_mb at the end of travel) and
    the cycle's rows."""
    env = dict(os.environ, WMM_SIM_STARTUP_TIMEOUT_S='60')
    proc = subprocess.run([sys.executable, '-m', 'wmm_sim.run_sim', '--out', str(tmp_path)],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    run = (tmp_path / 'latest').resolve()
    metrics = json.loads((run / 'metrics.json').read_text())
    assert metrics['cycle'] == 'weld' and metrics['weld']['outcome'] == 'COMPLETED'
    assert metrics['weld']['distance_m'] == pytest.approx(0.35, abs=1e-3)
    assert metrics['sim_time_s'] < 60.0                     # about a minute of simulated time
    failed = [r['claim'] for r in metrics['claims'] if not r['pass']]
    assert not failed, (failed, proc.stdout[-3000:])
    assert {'fig16_torch_velocity.png', 'fig17_errors_e1_e3_run.png'} <= {p.name for p in (run / 'plots').iterdir()}
    # the weld record: PASS against the default procedure, in the run directory, plotted, and rebuilt from
    # the bag to the same record
    q = metrics['weld']['quality']
    assert q['verdict'] == 'PASS' and q['flagged'] == [] and q['record'] == 'weld_record_1.json', q
    # 0.8 * 22 V * 160 A / 7.5 mm/s = 0.3755 kJ/mm, at the measured speed and with the read-back's noise
    assert q['heat_input_kj_mm']['mean'] == pytest.approx(0.3755, abs=0.01)
    assert (run / 'plots' / 'weld_record.png').is_file()
    record = json.loads((run / 'weld_record_1.json').read_text())
    assert record['summary']['length_m'] == pytest.approx(0.35, abs=2e-3) and record['outcome'] == 'COMPLETED'
    assert len(record['rows']) == pytest.approx(350, abs=3)
    rep = subprocess.run([sys.executable, '-m', 'wmm_sim.weld_report', str(run / 'bag'), '--out', str(tmp_path / 'r'),
                          '--compare', str(run / 'weld_record_1.json')], capture_output=True, text=True, timeout=120)
    assert rep.returncode == 0 and 'equal' in rep.stdout, rep.stdout + rep.stderr


def test_the_operator_client_welds_on_the_launch_files_sim_graph(ros_graph, ros_node, tmp_path):
    """`ros2 launch wmm_sim sim.launch.py` (its defaults: lockstep, the weld cycle; one process per node
    here) stands still until `ros2 run wmm_control weld --length 0.02` welds: exit 0, COMPLETED."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from wmm_control import topics
    from wmm_sim import graph as G
    from wmm_test_support.launch_files import load_launch_file
    from wmm_test_support.graph_probe import wait_exit, wait_until
    from pathlib import Path
    mod = load_launch_file(Path(__file__).resolve().parents[1] / 'launch' / 'sim.launch.py')
    values = {name: default for name, default, _ in mod.ARGUMENTS}
    values.update(composed='false', duration='120')
    specs = mod.specs_from(values)
    assert any(s.executable == topics.WELD_SUPERVISOR for s in specs) and specs == G.sim_graph(
        G.SimOptions(cycle=G.MAIN_JOB_CYCLE, duration_s=120.0, exit_on_done=False))
    diags = ros_node.collect(topics.DIAGNOSTICS, DiagnosticArray)
    for s in specs:
        ros_graph.start_spec(s)

    def holding():
        return any(st.name == topics.SIM and st.message.startswith('lockstep: holding') for a in diags for st in a.status)
    wait_until(holding, 60, ros_node.spin, 'the sim holding at t_1 for a goal', on_timeout=ros_graph.report)
    # held for a goal (here beyond the controllers' 1 s no-step check), the controllers are idle, not in error
    def ctrl():
        return [st for a in diags for st in a.status if st.name == topics.MANIPULATOR_CONTROLLER]
    wait_until(lambda: any('idle: no control step' in st.message for st in ctrl()), 30, ros_node.spin,
               'the controller idle while the sim holds', on_timeout=ros_graph.report)
    assert not any(st.level == DiagnosticStatus.ERROR for st in ctrl()), [st.message for st in ctrl()]
    client = ros_graph.start('wmm_control', 'weld', extra_args=['--length', '0.02'], label='weld')
    wait_exit(client, 120, ros_node.spin, 'the weld client to exit')
    assert client.popen.returncode == 0, client.log()
    assert client.log().splitlines()[-1].startswith('COMPLETED: '), client.log()


def test_the_lockstep_sim_steps_idle_until_a_goal_would_be_accepted(ros_graph, ros_node):
    """The sim holds sim time for a goal only from a step whose checks pass: held at t_1 with a check
    failing (once: a t_0 command lost to discovery, so "controllers alive" never came) it waited
    forever. Here the e-stop is pressed (latched) before the graph starts: sim time runs on, idle,
    with the failing check named; released and reset, the sim holds, and a goal welds COMPLETED."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Bool
    from wmm_control import topics
    from wmm_sim import graph as G
    from wmm_test_support.graph_probe import wait_exit, wait_until
    estop = ros_node.node.create_publisher(Bool, topics.ESTOP, QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    estop.publish(Bool(data=True))
    diags = ros_node.collect(topics.DIAGNOSTICS, DiagnosticArray)
    specs = G.sim_graph(G.SimOptions(cycle='weld', duration_s=3600.0))
    # the supervisor first, until it reports the e-stop: pressed before t_0 of the run, whatever the
    # discovery order of the rest
    ros_graph.start_spec(next(s for s in specs if s.executable == topics.WELD_SUPERVISOR))

    def supervisor_checks():
        return [kv.value for a in diags for st in a.status if st.name.startswith(topics.WELD_SUPERVISOR)
                for kv in st.values if kv.key == 'checks']
    wait_until(lambda: any('no e-stop' in c for c in supervisor_checks()), 60, ros_node.spin,
               "the supervisor's checks naming the pressed e-stop", on_timeout=ros_graph.report)
    for s in specs:
        if s.executable != topics.WELD_SUPERVISOR:
            ros_graph.start_spec(s)

    def sim_says(prefix):
        return [st.message for a in diags for st in a.status if st.name == topics.SIM and st.message.startswith(prefix)]

    def held_at():
        said = sim_says('lockstep: holding at t = ')
        return float(said[-1].split('t = ')[1].split(' s')[0]) if said else None
    # both checks failing at once: the controllers latched the pressed e-stop too. A release before they
    # had it (transient local, depth 1) would leave them nothing to latch, and the checks pass at t_2
    wait_until(lambda: any('no e-stop' in m and 'controllers not in safe stop' in m
                           for m in sim_says('lockstep: stepping idle until')), 60, ros_node.spin,
               "the sim stepping idle on the supervisor's failing checks 'no e-stop' and 'controllers not in "
               "safe stop'", on_timeout=ros_graph.report)
    assert held_at() is None, 'held for a goal while a check failed'
    estop.publish(Bool(data=False))
    reset = ros_graph.start('wmm_control', 'estop_reset', label='estop_reset')
    wait_exit(reset, 60, ros_node.spin, 'estop_reset to exit')
    assert reset.popen.returncode == 0, reset.log()
    wait_until(lambda: held_at() is not None, 60, ros_node.spin, 'the sim holding once the checks pass',
               on_timeout=ros_graph.report)
    assert held_at() > 2 * 0.01, 'sim time did not run on while the check failed'
    client = ros_graph.start('wmm_control', 'weld', extra_args=['--length', '0.02'], label='weld')
    wait_exit(client, 120, ros_node.spin, 'the weld client to exit')
    assert client.popen.returncode == 0, client.log()
    assert client.log().splitlines()[-1].startswith('COMPLETED: '), client.log()


ARC_LOSS_AT = 0.15      # [m] along the weld from its first arc


@pytest.mark.fault_matrix(fault='make sim: the arc drops 0.15 m along the weld (power source, weld_inject '
                          "'arc_drop@0.15')", checked='arc_recovery backs up with the arc off and strikes again; '
                          'COMPLETED, weld.restarts 1, re-struck restart_overlap behind the loss +-1 mm on s_R')
def test_an_arc_lost_mid_seam_is_struck_again_the_overlap_behind_it(tmp_path):
    """make sim's weld with the power source's arc dropped 0.15 m along the weld (the sim's weld_inject
    'arc_drop@0.15', armed at start; what a fault option of make sim passes): the cycle's arc_recovery
    backs the reference up and strikes again; COMPLETED with one restart, re-struck restart_overlap
    behind the loss within +-1 mm on the seam's truth s_R, in metrics.json (weld.restarts,
    weld.restart_zones) and in the result."""
    from wmm_control.weld_schedule import SCHEDULES
    overlap = SCHEDULES['default'].restart_overlap
    code = ('import sys; from wmm_sim import run_sim as R; a = R.parse_args(sys.argv[1:]); '
            f'a.weld_inject = "arc_drop@{ARC_LOSS_AT}"; sys.exit(R.run_graph(a, R.make_run_dir(a.out)))')
    env = dict(os.environ, WMM_SIM_STARTUP_TIMEOUT_S='60')
    proc = subprocess.run([sys.executable, '-c', code, '--cycle', 'weld', '--length', '0.2', '--duration', '80',
                           '--out', str(tmp_path), '--no-plots'], capture_output=True, text=True, timeout=400, env=env)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    run = (tmp_path / 'latest').resolve()
    weld = json.loads((run / 'metrics.json').read_text())['weld']
    s = load_series(run / 'series.npz')
    print(f"\nweld {weld['outcome']}: {weld['reason']}; restarts {weld['restarts']}: {weld.get('restart_zones')} "
          f"(arc on at {weld['arc_on_at_m']}); cycle's {weld.get('restart_zones_cycle')}")
    assert weld['outcome'] == 'COMPLETED', weld
    assert weld['restarts'] == 1 and len(weld['restart_zones']) == 1, weld
    z = weld['restart_zones'][0]
    assert z['lost_at_m'] - weld['arc_on_at_m'] == pytest.approx(ARC_LOSS_AT, abs=1e-3), (z, weld['arc_on_at_m'])
    assert z['overlap_m'] == pytest.approx(overlap, abs=1e-3), z
    assert z['restruck_at_m'] - weld['arc_on_at_m'] == pytest.approx(ARC_LOSS_AT - overlap, abs=1e-3)
    lost, restruck = weld['restart_zones_cycle'][0]['lost_at_m'], weld['restart_zones_cycle'][0]['restruck_at_m']
    assert lost - restruck == pytest.approx(overlap, abs=1e-3)
    assert weld['distance_m'] == pytest.approx(0.2, abs=1e-3)
    # the recovery in the series: the reference backing up with the arc off, the phases in order
    rec = _phase(s, 'arc_recovery')
    v_r, arc = np.asarray(s['v_r']), np.asarray(s['arc_established'], bool)
    assert rec.any() and v_r[rec].min() < 0 and not (arc & (v_r < 0)).any()
    assert (v_r < 0).sum() and not (v_r[~rec] < 0).any()
    assert list(weld['phases'])[:7] == ['idle', 'acquire', 'pre_flow', 'arc_start', 'travel', 'arc_recovery',
                                        'ramp_down'], weld['phases']
    assert 'arc restart 1 (arc_recovery)' in {r['claim'] for r in
                                               json.loads((run / 'metrics.json').read_text())['claims']}
    assert '1 arc restart(s)' in proc.stdout
def test_a_run_cut_by_the_duration_exits_non_zero_and_says_so(tmp_path):
    """--duration shorter than the weld needs: the sim stops at it mid-travel, the weld has no outcome,
    the exit status is EXIT_CUT and the last line says the run was cut."""
    from wmm_sim.run_sim import EXIT_CUT
    proc, metrics, s = _run(tmp_path, length=0.35, duration=12, code=(EXIT_CUT,))
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith('run_sim: cut by --duration 12 s at sim t = 12.00 s in phase travel (NOT completed'), last
    assert metrics['cut_by_duration'] and not metrics['completed'] and metrics['weld']['outcome'] is None
    assert PHASES[int(s['phase_index'][-1])] == 'travel'


def test_a_weld_at_a_non_default_speed_measures_the_rows_against_it(tmp_path):
    """--speed 8.5mm/s, no --duration: the run lasts what the goal needs (the weld completes), the speed
    rows are measured against 8.5 mm/s (the paper's +-1, the schedule's tolerance) and pass (against
    7.5 mm/s the production band 7.0..8.0 would fail), the rows that cannot mean anything on a 0.1 m weld
    (E_mb: under 3 time constants of the e5 loop) are n/a with the reason, and the exit status is 0. (The
    default procedure's windows hold 8.5 mm/s: its heat input 0.33 kJ/mm; at 10 mm/s the weld record is
    rightly FLAGGED, Q 0.28 below the window's 0.30.)"""
    proc, metrics, s = _run(tmp_path, '--speed', '8.5mm/s', length=0.1, duration=None)
    assert metrics['weld']['outcome'] == 'COMPLETED'
    assert metrics['goal']['speed_mm_s'] == pytest.approx(8.5)
    by = {r['key']: r for r in metrics['claims']}
    assert by['speed_paper']['paper'] == '8.5 +- 1 mm/s (Fig. 16)' and by['speed_paper']['result'] == 'PASS'
    assert by['speed_production']['paper'] == '8.0..9.0 mm/s' and by['speed_production']['result'] == 'PASS'
    assert 8.0 <= metrics['ee_speed_mm_s']['p5'] <= metrics['ee_speed_mm_s']['p95'] <= 9.0
    for key in ('e_mb_paper', 'e5_production'):
        assert by[key]['result'] == 'n/a' and 'e5 loop' in by[key]['why'], by[key]
        assert f'n/a: {by[key]["claim"]}: {by[key]["why"]}' in proc.stdout
    assert proc.stdout.strip().splitlines()[-1].startswith('run_sim: completed: ')
