"""Console scripts of wmm_sim (setup.py points here): each runs its main() under
wmm_control.deps.entry, so a missing dependency is one line naming it and its install command, exit 1."""
from wmm_control.deps import entry

sim = entry('wmm_sim.nodes.sim_node:main')
composed_sim = entry('wmm_sim.composed:main', needs=('yaml', 'mcap', 'mcap_ros2'))
board_emulators = entry('wmm_sim.nodes.board_emulators:main')
run_sim = entry('wmm_sim.run_sim:main', needs=('yaml', 'mcap', 'mcap_ros2', 'matplotlib'))
recorder = entry('wmm_sim.nodes.recorder:main', needs=('yaml', 'mcap', 'mcap_ros2'))
player = entry('wmm_sim.nodes.player:main', needs=('mcap', 'mcap_ros2'))
plot_bag = entry('wmm_sim.plot_bag:main', needs=('mcap', 'mcap_ros2', 'matplotlib'))
replay_check = entry('wmm_sim.replay_check:main', needs=('yaml', 'mcap', 'mcap_ros2'))
weld_report = entry('wmm_sim.weld_report:main', needs=('mcap', 'mcap_ros2'))
foxglove_view = entry('wmm_sim.nodes.foxglove_view:main', needs=('foxglove',))
