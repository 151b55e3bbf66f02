"""Recording the stack: rosbag2 bags in MCAP storage (no ROS import here; the node is nodes/recorder_node.py)."""
