"""BSDF plugins, registered by Mitsuba plugin name. See :mod:`.base` for the conventions."""

from .base import BSDFKind, BSDFSample
from .blend import BlendBSDF
from .conductor import Conductor, RoughConductor
from .dielectric import Dielectric, RoughDielectric, ThinDielectric
from .diffuse import Diffuse
from .plastic import Plastic, RoughPlastic
from .principled import Principled, PrincipledThin

#: plugin name -> kind class. ``twosided`` and ``ref`` are handled by the scene loader.
BSDF_PLUGINS: dict[str, type[BSDFKind]] = {
    k.name: k for k in (Diffuse, Conductor, RoughConductor, Dielectric, RoughDielectric, ThinDielectric, Plastic,
                       RoughPlastic, Principled, PrincipledThin, BlendBSDF)
}

__all__ = ["BSDFKind", "BSDFSample", "BSDF_PLUGINS"]
