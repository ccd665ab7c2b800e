import os
import pathlib

# Tests read the Cassie model offline from the workspace copy unless told otherwise.
_SHARED = pathlib.Path(__file__).resolve().parents[1].parent / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and _SHARED.is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_SHARED)
os.environ.setdefault("MUJOCO_GL", "egl")
