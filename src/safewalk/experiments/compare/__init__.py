"""``safewalk compare``: every method on one scenario, side by side with the paper's results.

:func:`compare` runs the baseline, cbf and cbf-dob episodes of a scenario on a pool of worker
processes and writes, into its output folder::

    comparison.md       the metrics of every method beside the values the paper reports
    comparison.json     the same, one record per method (the paper's values under "paper")
    fig4.png            the paper's Figure 4: (a, b) snapshots of the baseline and of the
                        proposed method, (c) pelvis paths with the boxes and their safety
                        disks, (d) step lengths, (e) base yaw, (f) barrier values h
    fig5.png            the paper's Figure 5: box masses estimated from the cbf run's contacts
    estimation.json     the numbers behind fig5.png
    video_<method>.mp4  tracking-camera video of each run, at normal playback speed
    <method>/           the run itself: summary.json, log.npz, snapshots.png

Modules: :mod:`~.jobs` (the simulate and render jobs of the workers), :mod:`~.run` (the
comparison: the pool, the snapshots to take, the outputs), :mod:`~.tables` (the paper's values,
the table, JSON and markdown) and :mod:`~.fig4` (Figure 4).

A method that is not implemented in this version (its episode raises ``NotImplementedError``)
is reported as "not available" in every output rather than failing the comparison.
"""

from safewalk.experiments.compare.fig4 import plot_fig4
from safewalk.experiments.compare.jobs import VideoOptions
from safewalk.experiments.compare.run import DEFAULT_WORKERS, Comparison, compare
from safewalk.experiments.compare.tables import (
    JSON_FIELDS,
    PAPER_RESULTS,
    MethodResult,
    format_table,
)

__all__ = ["DEFAULT_WORKERS", "JSON_FIELDS", "PAPER_RESULTS", "Comparison", "MethodResult",
           "VideoOptions", "compare", "format_table", "plot_fig4"]
