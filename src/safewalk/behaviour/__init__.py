"""Where to walk: goal navigation, probing of unknown boxes and the safety planner's schedule.

All MuJoCo-free; ``command.Behaviour`` turns them into one velocity command per control tick.
"""
