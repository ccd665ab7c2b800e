import os
import pathlib

# Tests read the Cassie model offline from the workspace copy unless told otherwise.
_SHARED = pathlib.Path(__file__).resolve().parents[1].parent / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and _SHARED.is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_SHARED)
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

# CI runs property tests on a fixed example sequence, so a red CI is reproducible.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(scope="session")
def compared(tmp_path_factory):
    """One ``safewalk compare`` of the shortened paper scenario, for every test_compare_* file."""
    import contextlib
    import io

    from compare_case import FPS, HEIGHT, SETS, WIDTH
    from safewalk.analysis import render
    from safewalk.cli import main
    from safewalk.world.scene import build_scene

    try:
        render.VideoRecorder(build_scene().model, width=WIDTH, height=HEIGHT).close()
    except render.RenderError as err:
        pytest.skip(f"offscreen rendering unavailable: {err}")
    out = tmp_path_factory.mktemp("compare")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["compare", "paper", "--out", str(out), *SETS, "--video-size",
                     f"{WIDTH}x{HEIGHT}", "--video-fps", str(FPS), "--quiet"])
    return code, out, printed.getvalue()
