"""wbc layer."""
