"""Integrators: the wavefront path tracer and its one-path reference."""

from .path_reference import render_reference_paths
from .path_tree import PathTreeIntegrator
from .path_wavefront import PathTracer, RenderStats

__all__ = ["PathTracer", "PathTreeIntegrator", "RenderStats", "render_reference_paths"]
