"""Console scripts of wmm_control (setup.py points here): each runs its main() under
wmm_control.deps.entry, so a missing dependency is one line naming it and its install command, exit 1."""
from wmm_control.deps import entry

manipulator_controller = entry('wmm_control.nodes.manipulator_controller:main', needs=('yaml',))
platform_controller = entry('wmm_control.nodes.platform_controller:main', needs=('yaml',))
estop_reset = entry('wmm_control.nodes.estop_reset:main')
weld_supervisor = entry('wmm_control.nodes.weld_supervisor:main', needs=('yaml',))
weld = entry('wmm_control.nodes.weld_client:main')
