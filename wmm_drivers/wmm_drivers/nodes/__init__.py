"""ROS nodes of wmm_drivers: thin rclpy glue over the ROS-free modules of the package."""
