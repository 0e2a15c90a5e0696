"""The operator client's command line and output (wmm_control.weld_cli), plain pytest."""
import math
from types import SimpleNamespace

import pytest

from wmm_control import weld_cli as cli


@pytest.mark.parametrize('text, value', [
    ('7.5mm/s', 0.0075), ('7.5 mm/s', 0.0075), ('0.0075m/s', 0.0075), ('0.0075', 0.0075), ('.01', 0.01),
    ('5e-3m/s', 0.005), ('20mm/s', 0.02), ('100mm/s', 0.1),
])
def test_speeds_in_mm_s_and_m_s(text, value):
    assert cli.parse_speed(text) == pytest.approx(value)


@pytest.mark.parametrize('text, words', [
    ('fast', 'not a speed'), ('7.5 km/h', 'not a speed'), ('7.5mm', 'not a speed'), ('', 'not a speed'),
    ('0', 'must be > 0'), ('-1mm/s', 'must be > 0'), ('nan', 'not a speed'), ('inf', 'not a speed'),
    ('7.5', 'did you mean 7.5mm/s'), ('0.5m/s', 'above the largest travel speed'), ('101mm/s', 'above'),
])
def test_a_bad_speed_is_one_line(text, words):
    with pytest.raises(cli.UsageError) as exc:
        cli.parse_speed(text)
    assert words in str(exc.value) and '\n' not in str(exc.value)


def test_defaults_come_from_the_schedule():
    o = cli.parse_args([])
    assert (o.speed, o.length, o.schedule, o.namespace, o.progress) == (0.0, 0.0, 'default', None, None)
    o = cli.parse_args(['--speed', '7.5mm/s', '--length', '0.4', '--schedule', 'thin_sheet',
                        '--namespace', 'robot1', '--timeout', '2', '--lines'])
    assert o.speed == pytest.approx(0.0075) and o.length == 0.4 and o.schedule == 'thin_sheet'
    assert o.namespace == '/robot1' and o.timeout == 2.0 and o.progress is False
    assert cli.parse_args(['--length', '400mm', '--bar']).length == pytest.approx(0.4)
    assert cli.parse_args(['--namespace', '/shop/robot2']).namespace == '/shop/robot2'


@pytest.mark.parametrize('argv, words', [
    (['--length', '-1'], '--length'), (['--length', 'far'], '--length'), (['--timeout', '0'], '--timeout'),
    (['--timeout', 'x'], '--timeout'), (['--schedule', 'a b'], '--schedule'), (['--namespace', '1x'], '--namespace'),
    (['--namespace', ''], '--namespace'), (['--nope'], 'unrecognized'), (['--speed'], 'expected one argument'),
    (['--bar', '--lines'], 'not allowed'), (['--speed', '7.5'], 'mm/s'),
])
def test_bad_usage_is_one_line(argv, words):
    with pytest.raises(cli.UsageError) as exc:
        cli.parse_args(argv)
    assert words in str(exc.value) and '\n' not in str(exc.value)


def test_progress_and_result_text():
    fb = SimpleNamespace(phase='travel', distance=0.1, travel_speed=0.0075, e1=0.0, e2=1e-4, e3=1e-3, arc_on=True)
    line = cli.progress_text(fb, 0.4)
    for words in ('travel', '0.1000/0.4000 m', '7.50 mm/s', 'e2  +0.100 mm', 'e3   +1.00 mrad', 'arc ON'):
        assert words in line, line
    assert cli.progress_bar(fb, 0.4, width=8).startswith('[##......]  25% travel')
    fb.phase, fb.distance = 'post_flow', 0.0
    assert cli.progress_bar(fb, 0.0, width=8).startswith('[#######.]  89% post_flow')   # 8 of 9 phases
    assert cli.PHASES[0] == 'checks' and 'arc_recovery' in cli.PHASES and cli.PHASES[-1] == 'done'
    res = SimpleNamespace(outcome=1, reason='cancelled in travel', distance=0.05, duration=9.5, e2_rms=2e-4)
    assert cli.result_text(res) == 'CANCELLED: cancelled in travel (welded 0.0500 m in 9.50 s, e2_rms 0.200 mm)'
    res = SimpleNamespace(outcome=0, reason='completed: length 0.3 m reached', distance=0.3, duration=50.0,
                          e2_rms=2e-4, restarts=1, restart_lost_at=[0.15], restart_restruck_at=[0.14])
    assert cli.result_text(res) == ('COMPLETED: completed: length 0.3 m reached (welded 0.3000 m in 50.00 s, '
                                    'e2_rms 0.200 mm; 1 arc restart: lost at 0.1500 m, re-struck at 0.1400 m)')
    assert math.isclose(cli.MAX_SPEED, 0.1)


# --- GoalSend: a lost goal response neither hangs the client nor hides a running weld -------------
def test_goal_send_an_answer_is_taken_at_once():
    from wmm_control.nodes.weld_client import GoalSend
    g = GoalSend(0.0, resend_s=3.0, status_wait_s=3.0)
    assert g.decide(0.1, [], False) == 'wait'
    assert g.decide(0.2, [True], False) == 'accepted'
    g = GoalSend(0.0)
    assert g.decide(0.2, [False], False) == 'rejected'          # a lone request's rejection is final


def test_goal_send_a_lost_response_is_re_sent_and_the_status_shows_the_goal():
    from wmm_control.nodes.weld_client import GoalSend
    g = GoalSend(0.0, resend_s=3.0, status_wait_s=3.0)
    assert [g.decide(t, [], False) for t in (1.0, 2.9)] == ['wait', 'wait']
    assert g.decide(3.0, [], False) == 'resend' and g.sent == 2
    assert g.decide(3.1, [], False) == 'wait'
    # the re-sent copy is refused (the server knows the id) while the status still lags: not final yet
    assert g.decide(3.5, [False], False) == 'wait'
    assert g.decide(4.0, [False], True) == 'accepted (status)'


def test_goal_send_a_rejection_of_every_copy_counts_once_the_status_had_its_time():
    from wmm_control.nodes.weld_client import GoalSend
    g = GoalSend(0.0, resend_s=3.0, status_wait_s=3.0)
    assert g.decide(3.0, [], False) == 'resend'
    assert g.decide(4.0, [False], False) == 'wait'
    assert g.decide(6.9, [False, False], False) == 'wait'
    assert g.decide(7.0, [False, False], False) == 'rejected'


def test_goal_send_the_status_alone_says_accepted():
    from wmm_control.nodes.weld_client import GoalSend
    assert GoalSend(0.0).decide(0.5, [], True) == 'accepted (status)'


def test_record_lines_name_the_verdict_and_every_flagged_stretch():
    from types import SimpleNamespace as NS
    res = NS(record='weld_wmm_20261225-010203_c1.json', verdict='FLAGGED', heat_input_mean=0.3812)
    info = NS(flagged_quantity=['voltage'], flagged_start_m=[0.1], flagged_end_m=[0.121], flagged_worst=[28.05],
              path='/r/x.json')
    assert cli.record_lines(res, info) == [
        'weld record weld_wmm_20261225-010203_c1.json: FLAGGED, mean heat input 0.381 kJ/mm',
        '  flagged: voltage from 0.1000 m to 0.1210 m, worst 28.05', '  record: /r/x.json']
    assert 'did not arrive' in cli.record_lines(res)[1]
    ok = NS(record='', verdict='PASS', heat_input_mean=0.375)
    none = NS(flagged_quantity=[], flagged_start_m=[], flagged_end_m=[], flagged_worst=[], path='')
    assert cli.record_lines(ok, none) == [
        'weld record (not written): PASS, mean heat input 0.375 kJ/mm']
