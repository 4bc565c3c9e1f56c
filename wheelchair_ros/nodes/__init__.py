"""Thin rclpy adapters: each node converts messages and calls wheelchair_ros.model / analysis."""
