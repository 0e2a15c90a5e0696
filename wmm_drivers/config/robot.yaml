# WMM robot PC: the five board drivers and the controllers' robot-side settings.
# Ports are udev symlinks (doc/protocol.md, "Ports"); calibration values come from the bench
# calibration of each sensor (defaults = the nominal design values of wmm_drivers.conversions).
# The base driver's wheel_radius / half_track are set by robot_graph.py from the control profile's
# geometry (r, b) so odometry and controllers share one geometry.
# Keys are '/**/<node>': rcl matches a plain '<node>' key only in the root namespace, and the robot may
# run under a namespace (robot.launch.py namespace:=NAME).
/**/touch_sensor_driver:
  ros__parameters:
    port: /dev/wmm_touch
    baud: 115200
    autostart: true            # no lifecycle manager on the robot; configure retries until the board answers
    hello_timeout_s: 1.0
    stale_timeout_s: 0.05      # 5 samples at 100 Hz
    calibration:
      roller_radius: 0.01545   # [m] Table 2: r_r = -e1/sin(e3) = 4 mm / sin(15 deg)
      adc_max: 4095
/**/joint_sensor_driver:
  ros__parameters:
    port: /dev/wmm_arm_joints
    baud: 115200
    autostart: true
    stale_timeout_s: 0.05
    rate_window_s: 0.05
/**/base_driver:
  ros__parameters:
    port: /dev/wmm_base
    baud: 115200
    autostart: true
    stale_timeout_s: 0.05
    # read-only at run time (ros2 param set is refused): the last line holds whatever a controller does
    command_timeout_s: 0.1     # > 5 control periods at 100 Hz; also the largest |now - stamp| of a command
    max_wheel_torque: 2.0      # [N m] refuse anything above (controller limit: 1.5 N m)
    expected_publisher: platform_controller   # the single node whose torques reach the motors
    max_board_watchdog_ms: 250 # configure fails if the board's watchdog is missing or longer (board: 200 ms)
    speed_window_s: 0.05
    calibration:
      ticks_per_rev: 4096
/**/arm_driver:
  ros__parameters:
    port: /dev/wmm_arm_motors
    baud: 115200
    autostart: true
    stale_timeout_s: 0.1       # motor status streams at 50 Hz
    # read-only at run time (ros2 param set is refused)
    command_timeout_s: 0.1
    max_joint_rate: 1.5        # [rad/s] refuse anything above (controller limit: 1.0 rad/s)
    expected_publisher: manipulator_controller
    max_board_watchdog_ms: 250
/**/weld_driver:
  ros__parameters:
    port: /dev/wmm_weld
    baud: 115200
    autostart: true
    stale_timeout_s: 0.05
    command_timeout_s: 0.5     # the weld supervisor streams WeldCommand at >= 10 Hz; silent longer -> arc + gas off
    refresh_period_s: 0.05     # re-send the outputs at 20 Hz: the board's watchdog (200 ms) trips only if we are gone
    # the arc interlock (read-only): the arc only in the live cycle of the supervisor, on a robot that moves
    expected_publisher: weld_supervisor
    stream_timeout_s: 0.02     # two control periods at 100 Hz without command, cycle or platform motion -> arc off
    interlock_period_s: 0.01   # one control period: how often the interlock is judged besides on every input
    max_standstill_s: 1.0      # cap on the schedules' max_standstill_s (platform still in travel, arc on)
    post_flow_s: 1.0           # gas after an abnormal arc off when the cycle names none
    calibration:
      current_gain: 0.125      # [A/count] shunt amplifier, 512 A full scale
      voltage_gain: 0.02       # [V/count] divider, 81.9 V full scale
      adc_max: 4095
/**/manipulator_controller:
  ros__parameters:
    trigger: timer
    control_rate_hz: 100.0
    input_timeout_s: 0.1
    require_cycle: true        # move only while the weld supervisor's /wmm/cycle enables it (a Weld goal)
/**/platform_controller:
  ros__parameters:
    trigger: timer
    control_rate_hz: 100.0
    input_timeout_s: 0.1
    require_cycle: true
/**/weld_supervisor:
  ros__parameters:
    trigger: sample            # step on each touch-sensor sample (the robot runs on the wall clock)
    schedule_file: ''          # '' = wmm_control/config/weld_schedules.yaml (installed)
    sensor_timeout_s: 0.1
    command_timeout_s: 0.1
    weld_state_timeout_s: 0.2
    seam_length: 0.0           # unknown on the robot: the touch sensor's seam-end signature decides
    records_dir: '~/wmm_weld_records'   # one weld record (JSON) a cycle, wmm_control/weld_record.py
