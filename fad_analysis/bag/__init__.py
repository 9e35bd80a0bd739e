"""Bags without rclpy: the recorder's writer, the reader and post-hoc report, and the check
that every tick is in the bag."""
