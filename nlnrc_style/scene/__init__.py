"""Scenes: the loaded :class:`Scene` and everything that builds it from a Mitsuba-style dict.

``model`` (the Scene object, materials table, integrator settings), ``loader`` (scene dicts and
files -> Scene), ``shapes``, ``transforms``, ``params`` (typed plugin parameters, also used by the
BSDF plugins), ``emitters``, ``camera``.

The model is imported here; the loader's entry points are imported on first use, because the
loader imports the BSDF plugins, which import :mod:`.params` and so this package.
"""

from typing import TYPE_CHECKING

from .model import (
    FRAME_DISK,
    FRAME_MESH,
    FRAME_SPHERE,
    UNBOUNDED_DEPTH,
    IntegratorSettings,
    MaterialTable,
    Scene,
    ShapeInfo,
)

if TYPE_CHECKING:
    from .loader import apply_overrides, load_scene_dict, load_scene_file, read_config_file, sensor_child

_LOADER_NAMES = ("apply_overrides", "load_scene_dict", "load_scene_file", "read_config_file", "sensor_child")

__all__ = ["FRAME_DISK", "FRAME_MESH", "FRAME_SPHERE", "UNBOUNDED_DEPTH", "IntegratorSettings", "MaterialTable",
           "Scene", "ShapeInfo", "apply_overrides", "load_scene_dict", "load_scene_file", "read_config_file",
           "sensor_child"]


def __getattr__(name: str):
    if name in _LOADER_NAMES:
        from . import loader

        return getattr(loader, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
