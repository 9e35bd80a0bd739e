"""The analysis on the graph (rclpy): the recording and live-margins node, its worker
process, and the observer the runner and the probes subscribe with."""
