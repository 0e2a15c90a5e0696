# Shared pytest set-up for every package's tests: loopback-only DDS on a claimed ROS_DOMAIN_ID, and
# the graph harness fixtures (test_support/wmm_test_support/pytest_plugin.py).
#
# Import the installed packages before collection: pytest's importlib mode would otherwise register
# the source folders (wmm_sim/, wmm_drivers/, ...: parents of <pkg>/test) as empty namespace packages
# and shadow the real ones from the colcon workspace.
import wmm_control  # noqa: F401
import wmm_drivers  # noqa: F401
import wmm_msgs.msg  # noqa: F401
import wmm_sim  # noqa: F401

pytest_plugins = ['wmm_test_support.pytest_plugin']
