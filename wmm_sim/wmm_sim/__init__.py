"""WMM simulation: ROS-free plant, seams and sensors; rclpy glue under nodes/."""
