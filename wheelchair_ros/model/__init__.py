"""The thesis's mechanics (chapters 6-9): pure numpy/scipy, never imports rclpy."""
