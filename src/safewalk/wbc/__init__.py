"""The whole-body controller and its compiled linear algebra.

:mod:`~.whole_body` is the controller (``WholeBodyController``, ``JointTargets``);
:mod:`~.kernels`, :mod:`~.linalg` and :mod:`~.tasks` are its numba kernels. Nothing is imported
here: the kernels compile at import (seconds in a fresh environment), so importing one module
must not import the others. ``__all__`` names the modules.
"""

__all__ = ["kernels", "linalg", "tasks", "whole_body"]
