"""The shortened paper scenario the test_compare_* files share (one run, see conftest.py)."""

WIDTH, HEIGHT, FPS = 64, 48, 10
SETS = ["--set", "duration_s=1.5"]
