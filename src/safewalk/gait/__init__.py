"""gait layer."""
