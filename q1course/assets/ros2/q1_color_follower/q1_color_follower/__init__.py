"""The Q1 colour follower's ROS 2 nodes: thin rclpy adapters around q1course.ros2_nodes."""
