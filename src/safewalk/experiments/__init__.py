"""Experiments: many episodes run in worker processes, and what is made of them.

:mod:`~safewalk.experiments.sweep` (Monte Carlo sweeps), :mod:`~safewalk.experiments.compare`
(every method on one scenario against the paper) and :mod:`~safewalk.experiments.margin` (the
CBF margin study) run episodes on the one process-pool policy of
:mod:`~safewalk.experiments.pool`. Nothing is imported here (the sweep must not load what the
comparison's figures and videos need); ``__all__`` names the modules.
"""

__all__ = ["compare", "margin", "pool", "sweep"]
