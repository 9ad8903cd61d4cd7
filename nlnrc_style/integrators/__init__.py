"""Integrators: the wavefront path tracer, the SRE path tree, the cache's sampler and cached
render, and the one-path reference; built from the vertex stages of :mod:`.engine`."""

from .nrc import CachedIntegrator, NRCSampler, TrainingPaths
from .path_reference import render_reference_paths
from .path_tree import PathTreeIntegrator
from .path_wavefront import PathTracer
from .stats import RenderStats
from .vertex import VertexRecords

__all__ = ["CachedIntegrator", "NRCSampler", "PathTracer", "PathTreeIntegrator", "RenderStats", "TrainingPaths",
           "VertexRecords", "render_reference_paths"]
