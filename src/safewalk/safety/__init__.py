"""Safety: control barrier functions on a planner point, the filters that enforce them, margins.

MuJoCo-free (numpy). Exported here: the disk barriers and their affine conditions
(:mod:`~.cbf`) and the fit of the robot's extent and tracking margin (:mod:`~.margin`). The
filters are the subpackage :mod:`~.filters`. The planner, :mod:`~.planner`, is imported from
its module and not re-exported: it reads `safewalk.config`, which imports the filters, so this
package importing it would make an import cycle.
"""

from safewalk.safety.cbf import DiskBarrier, barrier_constraint, footprint_radius, margin_for_extent
from safewalk.safety.margin import MarginFit, fit_margin

__all__ = ["DiskBarrier", "MarginFit", "barrier_constraint", "fit_margin", "footprint_radius",
           "margin_for_extent"]
