"""Offline studies: the mass estimates of Fig. 5, the DOB stability analysis, rendering.

Nothing is imported here: the modules are independent tools (``dob_stability`` also runs as
``python -m safewalk.analysis.dob_stability``; ``render`` needs MuJoCo's renderer), each
imported on its own. ``__all__`` names the modules.
"""

__all__ = ["dob_stability", "estimation", "render"]
