"""rosbag2-compatible MCAP files: message definitions, writing from serialized messages, reading back.

No rclpy import here: the definitions come from the interface files installed in the ROS prefix,
so bags can be written and read in any Python process.
"""
