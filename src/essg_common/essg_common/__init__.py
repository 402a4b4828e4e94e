"""Plumbing every ESSG package shares; the pure modules (config, files, errors) import without rclpy."""
