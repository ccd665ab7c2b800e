"""Provisioning of MuJoCo Menagerie's Cassie through the ``mujoco_menagerie`` package.

Online, ``mujoco_menagerie`` downloads and caches the model on first use; offline,
``MENAGERIE_ROOT`` must point at a folder holding ``agility_cassie/`` (the project's CI points it
at ``../shared/menagerie``). The model files are never copied into this project.
"""

from __future__ import annotations

import pathlib

import mujoco
import mujoco_menagerie

from safewalk.robots.cassie.constants import MENAGERIE_NAME


class ModelNotFoundError(RuntimeError):
    """The Cassie model could neither be found under MENAGERIE_ROOT nor downloaded."""


def cassie_dir() -> pathlib.Path:
    """Folder of the Menagerie Cassie model (``cassie.xml``, ``scene.xml``, ``assets/``).

    Returns:
        The model folder.

    Raises:
        ModelNotFoundError: Neither ``MENAGERIE_ROOT`` nor a download gave the model; the message
            says what to set.
    """
    try:
        path = pathlib.Path(mujoco_menagerie.get(MENAGERIE_NAME).path())
    except Exception as exc:  # the package raises several error types (download, checksum, root)
        raise ModelNotFoundError(
            f"cannot load the Cassie model ({exc}). Either set MENAGERIE_ROOT to a folder that "
            f"holds '{MENAGERIE_NAME}/' (for example MENAGERIE_ROOT=../shared/menagerie), or "
            "allow mujoco_menagerie to download and cache it (needs network on first use)."
        ) from exc
    if not (path / "scene.xml").is_file():
        raise ModelNotFoundError(
            f"{path} has no scene.xml; set MENAGERIE_ROOT to a folder holding '{MENAGERIE_NAME}/'."
        )
    return path


def cassie_scene_spec() -> mujoco.MjSpec:
    """The unmodified Menagerie Cassie scene (robot, floor, light) as an editable ``MjSpec``."""
    return mujoco.MjSpec.from_file(str(cassie_dir() / "scene.xml"))
