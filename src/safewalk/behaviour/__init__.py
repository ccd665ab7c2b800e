"""Where to walk: goal navigation, probing of unknown boxes, and their scheduling with the safety
planner into one velocity command per control tick (MuJoCo-free)."""
