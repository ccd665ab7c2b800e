"""Provisioning of MuJoCo Menagerie's Cassie through the ``mujoco_menagerie`` package.

Online, ``mujoco_menagerie`` downloads and caches the model on first use; offline,
``MENAGERIE_ROOT`` must point at a folder holding ``agility_cassie/`` (the project's CI points it
at ``../shared/menagerie``). A relative ``MENAGERIE_ROOT`` is taken from the current directory
when it is read and resolved to an absolute path there (:func:`menagerie_root`). The model files
are never copied into this project.
"""

from __future__ import annotations

import os
import pathlib

import mujoco
import mujoco_menagerie

from safewalk.robots.cassie.constants import MENAGERIE_NAME


class ModelNotFoundError(RuntimeError):
    """The Cassie model could neither be found under MENAGERIE_ROOT nor downloaded."""


def menagerie_root() -> pathlib.Path | None:
    """``MENAGERIE_ROOT`` as an absolute path, or None when it is unset or empty.

    A relative value is resolved against the current directory now, once, and the absolute
    path is what the model is looked up in: ``mujoco_menagerie`` would keep the relative path
    and so find the model only from the one folder it was written for. ``~`` is expanded.

    Returns:
        The resolved folder (it need not exist), or None.
    """
    raw = os.environ.get("MENAGERIE_ROOT", "")
    return pathlib.Path(raw).expanduser().resolve() if raw else None


def _root_text(root: pathlib.Path) -> str:
    """How the error lines name the root: the resolved path, and the value set if it differs."""
    raw = os.environ.get("MENAGERIE_ROOT", "")
    return f"{root}" if raw == str(root) else f"{root} (from MENAGERIE_ROOT={raw})"


def cassie_dir() -> pathlib.Path:
    """Folder of the Menagerie Cassie model (``cassie.xml``, ``scene.xml``, ``assets/``).

    Returns:
        The model folder: ``<MENAGERIE_ROOT>/agility_cassie`` (absolute) when
        ``MENAGERIE_ROOT`` is set, else ``mujoco_menagerie``'s cache, downloaded on first use.

    Raises:
        ModelNotFoundError: Neither ``MENAGERIE_ROOT`` nor a download gave the model; the message
            names the resolved folder it looked in and says what to set.
    """
    root = menagerie_root()
    if root is not None:
        try:
            # The resolved root given explicitly: the package's default would re-read the
            # relative value, relative to whatever the current directory is then.
            path = pathlib.Path(
                mujoco_menagerie.get(MENAGERIE_NAME).path(mujoco_menagerie.Cache(root=root)))
        except Exception as exc:  # the package raises MenagerieError, or OSError from the disk
            raise ModelNotFoundError(
                f"cannot load the Cassie model: no folder '{MENAGERIE_NAME}/' in "
                f"{_root_text(root)}; set MENAGERIE_ROOT to a folder that holds it (a relative "
                "path is taken from the current directory), or unset it to let "
                "mujoco_menagerie download and cache the model (needs network on first use)"
            ) from exc
        return _checked(path)
    try:
        path = pathlib.Path(mujoco_menagerie.get(MENAGERIE_NAME).path())
    except Exception as exc:  # the package raises several error types (download, checksum)
        raise ModelNotFoundError(
            f"cannot load the Cassie model ({exc}). Either set MENAGERIE_ROOT to a folder that "
            f"holds '{MENAGERIE_NAME}/' (a relative path is taken from the current directory), "
            "or allow mujoco_menagerie to download and cache it (needs network on first use)."
        ) from exc
    return _checked(path)


def _checked(path: pathlib.Path) -> pathlib.Path:
    """``path`` if it holds the model's ``scene.xml``; else a `ModelNotFoundError` naming it."""
    if not (path / "scene.xml").is_file():
        raise ModelNotFoundError(
            f"{path} has no scene.xml; set MENAGERIE_ROOT to a folder holding '{MENAGERIE_NAME}/'."
        )
    return path


def cassie_scene_spec() -> mujoco.MjSpec:
    """The unmodified Menagerie Cassie scene (robot, floor, light) as an editable ``MjSpec``."""
    return mujoco.MjSpec.from_file(str(cassie_dir() / "scene.xml"))
