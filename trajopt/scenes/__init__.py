"""Built-in scenes: the environments of the two papers and a small demo.

The scenes are YAML files of ``spec/scene.md`` shipped inside this package
(``trajopt/scenes/data/<name>.yaml``).  They are written by the deterministic
generator ``tools/make_scenes.py`` (fixed seeds) and committed; how each was
chosen, and the figures measured on it, are in ``docs/scenes.md``.

>>> from trajopt.scenes import list_scenes, load_builtin
>>> [s.name for s in list_scenes()][:2]
['demo', 'paper000-env1']
>>> scene = load_builtin("paper001-3d-corridor")  # doctest: +SKIP

Importing this package is cheap: it reads no file until a scene is listed
or loaded, and imports :mod:`trajopt.world` only to load one.
"""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from trajopt.core.errors import SceneError

if TYPE_CHECKING:  # pragma: no cover
    from trajopt.world.scene import Scene

__all__ = ["SUMMARIES", "SceneInfo", "list_scenes", "load_builtin", "scene_names", "scene_path"]

#: One-line summary of every built-in scene, by name (the catalogue; the
#: generator writes one file per entry).
SUMMARIES: dict[str, str] = {
    "demo": "small 3D default scene of `trajopt demo`: one sphere, one cylinder, two boxes, one polyhedron",
    "paper000-env1": "paper 000 environment 1: 20 x 20 x 2 km threat field, 12 radar/artillery zones "
    "(moderately dense), start-goal 16.5 km",
    "paper000-env2": "paper 000 environment 2: 20 x 20 x 2 km threat field, 16 radar/artillery zones "
    "(dense, a long detour), start-goal 16.5 km",
    "paper000-env3": "paper 000 environment 3: 20 x 20 x 2 km threat field, 20 radar/artillery zones "
    "(dense, a threaded route), start-goal 16.5 km",
    "paper001-2d-simple": "paper 001 simple 2D map: 200 m x 200 m, 8 static obstacles and 2 movers, "
    "corner to corner",
    "paper001-2d-complex": "paper 001 complex 2D map: 200 m x 200 m, 2 barriers, 28 clutter obstacles "
    "and 4 movers, corner to corner",
    "paper001-3d-simple": "paper 001 simple 3D cube: 20 m, 20 boxes/polyhedra and 3 movers, R = 0.3 m, "
    "corner to corner",
    "paper001-3d-corridor": "paper 001 narrow corridor: 20 m cube split by a wall with one 1.5 m hole, "
    "R = 0.3 m",
}


class SceneInfo(NamedTuple):
    """What :func:`list_scenes` tells about a built-in scene.

    Attributes
    ----------
    name : str
        Name to pass to :func:`load_builtin` (also the scene's ``name`` key).
    summary : str
        One line: what the scene is.
    dim : int
        2 or 3.
    n_obstacles : int
        Number of obstacles, moving ones included.
    """

    name: str
    summary: str
    dim: int
    n_obstacles: int


def scene_names() -> list[str]:
    """Names of the built-in scenes, sorted."""
    return sorted(SUMMARIES)


def _unknown(name: str) -> SceneError:
    return SceneError("scene", f"unknown built-in scene (valid: {', '.join(scene_names())})", name)


def scene_path(name: str) -> Path:
    """Path of the YAML file of built-in scene ``name``.

    Raises
    ------
    SceneError
        If ``name`` is not a built-in scene; the message lists the valid names.
    """
    if name not in SUMMARIES:
        raise _unknown(name)
    return Path(str(resources.files(__name__).joinpath("data", f"{name}.yaml")))


@functools.cache
def _info(name: str) -> SceneInfo:
    import yaml

    data = yaml.safe_load(scene_path(name).read_text(encoding="utf-8"))
    return SceneInfo(
        name, SUMMARIES[name], len(data["bounds"]["min"]), len(data.get("obstacles") or [])
    )


def list_scenes() -> list[SceneInfo]:
    """The built-in scenes, sorted by name.

    Reads (once) each file's bounds and obstacle list to report the dimension
    and obstacle count; does not validate the scene (:func:`load_builtin`
    does).
    """
    return [_info(name) for name in scene_names()]


def load_builtin(name: str) -> Scene:
    """Load built-in scene ``name`` with :func:`trajopt.world.scene.load_scene`.

    Parameters
    ----------
    name : str
        One of the names of :func:`list_scenes`, e.g. ``"paper000-env1"``.

    Returns
    -------
    Scene
        The validated, immutable scene; ``scene.source`` is the file's path.

    Raises
    ------
    SceneError
        If ``name`` is unknown (the message lists the valid names) or the
        file breaks ``spec/scene.md``.
    """
    from trajopt.world.scene import load_scene

    return load_scene(scene_path(name))
