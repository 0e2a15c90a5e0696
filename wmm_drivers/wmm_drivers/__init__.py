"""WMM board drivers: ROS-free wire protocol and conversions; rclpy glue under nodes/."""
