"""Motion-capture processing (thesis chapters 3-5): pure numpy/scipy, never imports rclpy."""
