"""safewalk: safety-critical biped locomotion in MuJoCo (H-LIP, WBC, CBF safety) on Cassie.

Importing the package loads nothing else; the layers are its subpackages (``README.md``).
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
