"""safewalk: safety-critical biped locomotion in MuJoCo (H-LIP, WBC, CBF safety) on Cassie."""

__version__ = "0.1.0"
