# Shared pytest set-up for every package's tests: loopback-only DDS on a claimed ROS_DOMAIN_ID, and
# the graph harness fixtures (wmm_control/wmm_control/testing/pytest_plugin.py).
pytest_plugins = ['wmm_control.testing.pytest_plugin']
