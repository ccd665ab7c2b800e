import os
import pathlib

# Tests read the Cassie model offline from the workspace copy unless told otherwise.
_SHARED = pathlib.Path(__file__).resolve().parents[1].parent / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and _SHARED.is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_SHARED)
os.environ.setdefault("MUJOCO_GL", "egl")

from hypothesis import settings  # noqa: E402

# CI runs property tests on a fixed example sequence, so a red CI is reproducible.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
