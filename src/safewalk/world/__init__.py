"""The simulated world: the MuJoCo scene, the controller's perception of the boxes, ground truth.

Exported here: the scene (:mod:`~.scene`) and the perception (:mod:`~.perception`). The ground
truth, :mod:`~.truth` (contact forces and clearances, for the runner's metrics and the tests
only), is imported from its module and not re-exported, so that loading the controller's
perception never loads it.
"""

from safewalk.world.perception import BoxObservation, BoxObserver, BoxPerception
from safewalk.world.scene import BoxSpec, Scene, build_scene

__all__ = ["BoxObservation", "BoxObserver", "BoxPerception", "BoxSpec", "Scene", "build_scene"]
