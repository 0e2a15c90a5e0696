"""Console scripts of wmm_drivers (setup.py points here): each runs its main() under
wmm_control.deps.entry, so a missing dependency is one line naming it and its install command, exit 1."""
from wmm_control.deps import entry

touch_sensor_driver = entry('wmm_drivers.nodes.touch_sensor_driver:main', needs=('serial',))
joint_sensor_driver = entry('wmm_drivers.nodes.joint_sensor_driver:main', needs=('serial',))
base_driver = entry('wmm_drivers.nodes.base_driver:main', needs=('serial',))
arm_driver = entry('wmm_drivers.nodes.arm_driver:main', needs=('serial',))
weld_driver = entry('wmm_drivers.nodes.weld_driver:main', needs=('serial',))
check = entry('wmm_drivers.preflight:main', needs=('serial', 'yaml'))
install_udev = entry('wmm_drivers.install_udev:main')
install_service = entry('wmm_drivers.service:main')
robot_service = entry('wmm_drivers.supervise:main')
