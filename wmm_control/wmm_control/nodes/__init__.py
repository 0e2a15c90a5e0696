"""ROS nodes of wmm_control: thin rclpy glue over the ROS-free modules of the package."""
