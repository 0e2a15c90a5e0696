"""ROS nodes of wmm_sim: thin rclpy glue over the ROS-free modules of the package."""
