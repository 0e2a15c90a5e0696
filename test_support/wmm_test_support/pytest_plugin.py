"""pytest fixtures for WMM tests (loaded by the repository's conftest.py).

- The whole test session gets one claimed ROS_DOMAIN_ID and the loopback-only DDS profile, applied
  before anything imports rclpy, so parallel runs never cross.
- ``ros_node``: an rclpy probe (``GraphProbe``) in the test process.
- ``ros_graph``: a ``RosGraph`` whose processes are always torn down; on failure the tail of every
  process log is appended to the report.
"""
from __future__ import annotations

import pytest

from wmm_test_support.graph_probe import GraphProbe
from wmm_sim.process_graph import RosGraph
from wmm_sim.dds_isolation import apply_local_dds_env, remove_zombie_shm_segments

DOMAIN_ID = apply_local_dds_env()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, 'rep_' + rep.when, rep)


@pytest.fixture(scope='session')
def rclpy_session():
    """rclpy initialised once for the session (Jazzy: ``rclpy.init()`` returns None)."""
    import rclpy
    rclpy.init()
    yield rclpy
    if rclpy.ok():
        rclpy.shutdown()


@pytest.fixture
def ros_node(rclpy_session, request):
    """A probe node in the test process, destroyed after the test."""
    name = 'wmm_test_probe_' + ''.join(c if c.isalnum() else '_' for c in request.node.name)[:40]
    probe = GraphProbe.own(rclpy_session.create_node(name))
    yield probe
    probe.close()


@pytest.fixture
def ros_graph(tmp_path, request):
    """Node processes for one test; every one is stopped at teardown, logs reported on failure."""
    graph = RosGraph(tmp_path / 'logs')
    yield graph
    rep_call = getattr(request.node, 'rep_call', None)
    graph.stop_all()   # first: a process hung past SIGINT writes its stacks (SIGABRT) into the logs reported
    if rep_call is not None and rep_call.failed:
        # onto the failed call's report itself: add_report_section now would go to the teardown report,
        # which pytest does not print when the teardown passes
        rep_call.sections.append(('Captured node logs', graph.report()))


@pytest.fixture
def emulators():
    """``make(cls, **kw)`` starts a board emulator (anything with start()/stop()); all stop at teardown."""
    made = []

    def make(cls, **kw):
        emu = cls(**kw).start()
        made.append(emu)
        return emu
    yield make
    for emu in made:
        emu.stop()


@pytest.fixture(scope='session')
def dds_domain_id():
    return DOMAIN_ID


# ============================================================================ fault matrix report
# wmm_sim/test/test_fault_*.py mark each test with @pytest.mark.fault_matrix(fault=..., checked=...);
# at the end of the session one row per case is printed: fault | what was checked | result.
FAULT_MATRIX_MARK = 'fault_matrix'
_FAULT_ROWS: dict = {}      # nodeid -> [fault, checked, result]; insertion order = run order


def pytest_configure(config):
    # the fault tests SIGKILL nodes on purpose: their Fast DDS segments would pile up in /dev/shm
    remove_zombie_shm_segments()
    config.addinivalue_line('markers', f'{FAULT_MATRIX_MARK}(fault, checked): one row of the fault matrix')


@pytest.hookimpl(hookwrapper=True, specname='pytest_runtest_makereport')
def pytest_runtest_makereport_fault_matrix(item, call):
    outcome = yield
    mark = item.get_closest_marker(FAULT_MATRIX_MARK)
    if mark is None:
        return
    rep = outcome.get_result()
    fault = mark.kwargs.get('fault', item.name)
    callspec = getattr(item, 'callspec', None)
    if callspec is not None:
        fault += f' [{callspec.id}]'
    row = _FAULT_ROWS.setdefault(item.nodeid, [fault,
                                               mark.kwargs.get('checked', ''), 'not run'])
    if rep.when == 'call' or rep.failed or rep.skipped:
        if hasattr(rep, 'wasxfail'):
            result = 'XFAIL: ' + (rep.wasxfail or '') if rep.skipped else 'XPASS'
        elif rep.skipped:
            result = 'SKIP'
        elif rep.failed:
            result = 'FAIL' if rep.when == 'call' else f'ERROR in {rep.when}'
        else:
            result = 'PASS'
        if row[2] in ('not run', 'PASS') or rep.failed:
            row[2] = result


def pytest_sessionfinish(session, exitstatus):
    remove_zombie_shm_segments()


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if not _FAULT_ROWS:
        return
    rows = list(_FAULT_ROWS.values())
    w_fault = max(len('fault'), *(len(r[0]) for r in rows))
    w_check = min(90, max(len('what was checked'), *(len(r[1]) for r in rows)))
    terminalreporter.write_sep('=', 'WMM fault matrix')
    terminalreporter.write_line(f'{"fault":<{w_fault}} | {"what was checked":<{w_check}} | result')
    terminalreporter.write_line(f'{"-" * w_fault}-+-{"-" * w_check}-+-------')
    for fault, checked, result in rows:
        terminalreporter.write_line(f'{fault:<{w_fault}} | {checked:<{w_check}} | {result}')


@pytest.fixture(scope='session')
def ros2_exe():
    """The real ``ros2`` (wmm_test_support.ros2_cli.ros2_tools); skipped with the reason where there is
    none, failed in CI, where the tier must run."""
    import os
    from wmm_test_support.ros2_cli import ros2_tools
    exe, why = ros2_tools()
    if exe is None:
        if os.environ.get('CI') == 'true':
            pytest.fail(f'the real ros2 CLI tier must run in CI: {why}')
        pytest.skip(why)
    return exe
