"""pytest fixtures for WMM tests (loaded by the repository's conftest.py).

- The whole test session gets one claimed ROS_DOMAIN_ID and the loopback-only DDS profile, applied
  before anything imports rclpy, so parallel runs never cross.
- ``ros_node``: an rclpy probe (``GraphProbe``) in the test process.
- ``ros_graph``: a ``RosGraph`` whose processes are always torn down; on failure the tail of every
  process log is appended to the report.
"""
from __future__ import annotations

import pytest

from wmm_control.testing.graph import GraphProbe, RosGraph
from wmm_control.testing.isolation import apply_local_dds_env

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
    node = rclpy_session.create_node(name)
    probe = GraphProbe(node)
    yield probe
    node.destroy_node()


@pytest.fixture
def ros_graph(tmp_path, request):
    """Node processes for one test; every one is stopped at teardown, logs reported on failure."""
    graph = RosGraph(tmp_path / 'logs')
    yield graph
    failed = getattr(request.node, 'rep_call', None) is not None and request.node.rep_call.failed
    report = graph.report() if failed else ''
    graph.stop_all()
    if failed:
        request.node.add_report_section('call', 'node logs', report)


@pytest.fixture(scope='session')
def dds_domain_id():
    return DOMAIN_ID
