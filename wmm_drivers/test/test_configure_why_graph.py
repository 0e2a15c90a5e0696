"""Drivers say why (issue 16, item 4), at the process level: a driver that cannot configure logs ONE
line naming the port and the cause, /diagnostics carries the same text, and the autostart retry logs
again only when the cause changes (no flood over many retry periods).

The causes: no such device, permission denied, locked by another process, no answer to the hello,
wrong protocol version. The number of failed configure attempts is read from the diagnostic value
``configure_failures``, so "several retry periods" is counted, never timed.
"""
import ctypes
import os
import sys
import tty

import pytest

from wmm_control import topics
from wmm_test_support.graph_probe import DiagnosticsWatch as Diag
from wmm_test_support.graph_probe import wait_until

pytestmark = pytest.mark.graph

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402

from wmm_drivers import protocol as P  # noqa: E402
from wmm_drivers import robot_graph  # noqa: E402
from wmm_sim import emulators as E  # noqa: E402
from wmm_sim.process_graph import executable_path  # noqa: E402

ERR, OK_ = DiagnosticStatus.ERROR, DiagnosticStatus.OK
# retry every 0.1 s: many retry periods pass within a test
FAST = {'reconnect_backoff_min_s': 0.05, 'reconnect_backoff_max_s': 0.1, 'diagnostics_period_s': 0.1,
        'hello_timeout_s': 0.2}
RETRIES = 5          # failed configure attempts with one cause before the log is counted


def failures(status) -> int:
    return int(Diag.value(status, 'configure_failures') or 0)


def logged(proc, levels=('WARN', 'ERROR')):
    """The text of every log line of ``proc`` at ``levels`` (rcutils: '[LEVEL] [stamp] [node]: text')."""
    out = []
    for line in proc.log().splitlines():
        if line.startswith(tuple(f'[{lv}]' for lv in levels)) and ']: ' in line:
            out.append(line.split(']: ', 1)[1])
    return out


def wait_failing(diag, graph, pred=lambda s: True, at_least=RETRIES, since_failures=0, what='configure failures'):
    return diag.wait(lambda s: s.level == ERR and failures(s) >= since_failures + at_least and pred(s), what, graph)


class FutureFirmware(E.TouchBoardEmulator):
    """A touch board whose firmware speaks the next protocol version."""

    def _handle(self, kind, port, msg):
        if isinstance(msg, P.HelloRequest):
            rate, wd = self._hello_fields(kind)
            self._send(port, P.Hello(int(kind), P.PROTOCOL_VERSION + 1, *E.FW_VERSION, rate, wd, self.serial_number))
        else:
            super()._handle(kind, port, msg)


def _point(link, target):
    tmp = f'{link}.tmp'
    os.symlink(target, tmp)
    os.replace(tmp, link)            # atomic, as udev does


@pytest.mark.fault_matrix(fault='board missing, then silent, then on the wrong protocol version (driver configure)',
                          checked='one ERROR line per cause naming port and cause, equal to the /diagnostics '
                                  'message, none more over 5+ retries each; configures once the right board answers')
def test_each_change_of_cause_is_one_line_and_the_diagnostic_says_the_same(ros_graph, ros_node, emulators, tmp_path):
    """no such device -> a device that does not answer the hello -> a board with the wrong protocol
    version -> the right board: one log line per cause, each equal to the diagnostic of its time."""
    port = tmp_path / 'wmm_touch'
    diag = Diag(ros_node, topics.TOUCH_SENSOR_DRIVER)
    proc = ros_graph.start('wmm_drivers', 'touch_sensor_driver', name=topics.TOUCH_SENSOR_DRIVER,
                           params={'port': str(port), 'autostart': True, **FAST})
    said = []

    st = wait_failing(diag, ros_graph, what='no such device, retried')
    said.append(st.message)
    assert st.message == (f'configure failed: cannot open serial port {port} at 115200 baud: '
                          f'no such file or directory.')
    assert logged(proc) == said

    master, slave = os.openpty()             # a device that says nothing
    try:
        tty.setraw(slave)
        _point(port, os.ttyname(slave))
        st = wait_failing(diag, ros_graph, lambda s: 'answered' in s.message, since_failures=failures(st),
                          what='no answer to the hello, retried')
        said.append(st.message)
        assert st.message == (f'configure failed: no touch-sensor board answered on {port} at 115200 baud '
                              f'within 0.2 s: wrong port, wrong baud rate or board not powered.')
        assert logged(proc) == said

        future = emulators(FutureFirmware, link_path=str(tmp_path / 'future_touch'))
        _point(port, os.readlink(future.path))
        st = wait_failing(diag, ros_graph, lambda s: 'protocol version' in s.message, since_failures=failures(st),
                          what='wrong protocol version, retried')
        said.append(st.message)
        assert st.message == (f'configure failed: the touch-sensor board on {port} speaks protocol version '
                              f'{P.PROTOCOL_VERSION + 1}, this driver needs {P.PROTOCOL_VERSION}: update its '
                              f'firmware.')
        assert logged(proc) == said
    finally:
        os.close(master)
        os.close(slave)

    good = emulators(E.TouchBoardEmulator, link_path=str(tmp_path / 'good_touch'))
    _point(port, os.readlink(good.path))
    st = diag.wait(lambda s: s.level == OK_ and Diag.value(s, 'state') == 'active', 'configured at last', ros_graph)
    assert failures(st) == 0
    assert logged(proc) == said              # configured: nothing more at WARN/ERROR
    ros_graph.assert_alive()


_DROP_DAC = '''
import ctypes, os, sys
libc = ctypes.CDLL(None, use_errno=True)
for cap in (1, 2):      # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH: root obeys file modes like any user
    if libc.prctl(24, cap, 0, 0, 0) != 0:     # PR_CAPBSET_DROP
        sys.exit('cannot drop capability %d: errno %d' % (cap, ctypes.get_errno()))
os.execv(sys.argv[1], sys.argv[1:])
'''


def _can_drop_dac() -> bool:
    import subprocess
    return subprocess.run([sys.executable, '-c', _DROP_DAC, '/bin/true']).returncode == 0


@pytest.mark.fault_matrix(fault='serial port not accessible (permission denied)',
                          checked='one ERROR line naming port, owner:group mode and the udev rule, equal to the '
                                  'diagnostic, over 5+ retries')
def test_permission_denied_is_named(ros_graph, ros_node, tmp_path):
    """A port the driver may not open. Run as root the driver process loses CAP_DAC_OVERRIDE (and
    CAP_DAC_READ_SEARCH) before exec, so the kernel applies the file mode to it as to any user."""
    port = tmp_path / 'wmm_touch'
    port.touch()
    port.chmod(0)
    argv = [str(executable_path('wmm_drivers', 'touch_sensor_driver'))]
    if os.geteuid() == 0:
        if not _can_drop_dac():
            pytest.skip('root without CAP_SETPCAP: permission cannot be denied to the driver here '
                        '(the wording is unit-tested in test_udev_rules.py)')
        argv = [sys.executable, '-c', _DROP_DAC, *argv]
    from wmm_control.graph_spec import ros_args
    diag = Diag(ros_node, topics.TOUCH_SENSOR_DRIVER)
    proc = ros_graph.start_command(argv + ros_args(topics.TOUCH_SENSOR_DRIVER,
                                                   {'port': str(port), 'autostart': True, **FAST}), 'touch')
    st = wait_failing(diag, ros_graph, what='permission denied, retried')
    assert st.message.startswith(f'configure failed: cannot open serial port {port} at 115200 baud: '
                                 f'permission denied; {port} is ')
    assert 'no group read/write' in st.message
    assert logged(proc) == [st.message]
    ros_graph.assert_alive()


@pytest.mark.fault_matrix(fault='serial port locked by another process (a second driver on the port)',
                          checked='one ERROR line naming the port and the pid holding it, equal to the diagnostic')
def test_a_port_locked_by_another_driver_is_named(ros_graph, ros_node, emulators, tmp_path):
    """Two drivers on one board: the second says the port is locked, and by which process."""
    emu = emulators(E.TouchBoardEmulator, link_path=str(tmp_path / 'touch'))
    d1 = Diag(ros_node, 'first_touch')
    d2 = Diag(ros_node, 'second_touch')
    first = ros_graph.start('wmm_drivers', 'touch_sensor_driver', name='first_touch',
                            params={'port': emu.path, 'autostart': True, **FAST})
    d1.wait(lambda s: s.level == OK_ and Diag.value(s, 'state') == 'active', 'first driver active', ros_graph)
    second = ros_graph.start('wmm_drivers', 'touch_sensor_driver', name='second_touch',
                             params={'port': emu.path, 'autostart': True, **FAST})
    st = wait_failing(d2, ros_graph, what='locked, retried')
    assert st.message == (f'configure failed: cannot open serial port {emu.path} at 115200 baud: it is locked by '
                          f'another process; pid {first.pid} (touch_sensor_driver) holds it: stop that process '
                          f'(a running driver or the wmm-robot service: sudo systemctl stop wmm-robot).')
    assert logged(second) == [st.message]
    ros_graph.assert_alive()


@pytest.mark.fault_matrix(fault='robot graph started with no boards connected',
                          checked='one line per driver; the logs do not grow over 10 more retries (no flood)')
def test_robot_graph_without_boards_logs_one_line_per_driver(ros_graph, ros_node, tmp_path):
    """robot.launch's drivers with no board connected: each says why once, then stays quiet while it
    retries (its whole log stops growing)."""
    specs = robot_graph.driver_specs()
    diags, procs = {}, {}
    for s in specs:
        diags[s.name] = Diag(ros_node, s.name)
        procs[s.name] = ros_graph.start_spec(s, params={**s.parameters, 'port': str(tmp_path / f'no_{s.name}'),
                                                        **FAST})
    seen = {}
    for name, d in diags.items():
        st = wait_failing(d, ros_graph, what=f'{name} failing')
        seen[name] = (failures(st), len(procs[name].log().splitlines()))
    for name, d in diags.items():
        st = wait_failing(d, ros_graph, at_least=2 * RETRIES, since_failures=seen[name][0],
                          what=f'{name} retrying')
        assert st.message == (f'configure failed: cannot open serial port {tmp_path / ("no_" + name)} at 115200 '
                              f'baud: no such file or directory.')
        assert logged(procs[name]) == [st.message], name
        assert len(procs[name].log().splitlines()) == seen[name][1], procs[name].log()
    ros_graph.assert_alive()


def test_configure_by_a_lifecycle_manager_fails_with_one_line(ros_graph, ros_node, tmp_path):
    """Without autostart (a lifecycle manager configures): the node first reports 'unconfigured'
    (WARN); each refused configure then is the one 'configure failed' line, not a second 'ERROR:' line
    for the change of level."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    name = topics.TOUCH_SENSOR_DRIVER
    port = tmp_path / 'wmm_touch'
    diag = Diag(ros_node, name)
    proc = ros_graph.start('wmm_drivers', 'touch_sensor_driver', name=name, params={'port': str(port), **FAST})
    diag.wait(lambda s: s.level == DiagnosticStatus.WARN, 'unconfigured WARN', ros_graph)
    change = ros_node.node.create_client(ChangeState, f'/{name}/change_state')
    wait_until(change.service_is_ready, 20, ros_node.spin, 'change_state', on_timeout=ros_graph.report)
    st = None
    for attempt in range(1, 4):
        # sent once per attempt (a transition is never re-sent); the attempt is seen in the diagnostics
        change.call_async(ChangeState.Request(transition=Transition(id=Transition.TRANSITION_CONFIGURE)))
        st = wait_failing(diag, ros_graph, at_least=attempt, what=f'configure attempt {attempt} refused')
    assert st.message == (f'configure failed: cannot open serial port {port} at 115200 baud: '
                          f'no such file or directory.')
    assert logged(proc) == [st.message]
    ros_graph.assert_alive()
