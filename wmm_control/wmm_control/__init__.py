"""WMM decentralized controllers (paper Sec. 3-4). Modules here are ROS-free unless under nodes/."""
