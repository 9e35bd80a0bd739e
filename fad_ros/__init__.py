"""What every rclpy node of fad shares: the node base, main and executor, the lockstep
watchdog, the realtime loop, input checks, health on /diagnostics, declared parameters."""
