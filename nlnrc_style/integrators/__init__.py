"""Integrators: the wavefront path tracer and its one-path reference."""

from .nrc import CachedIntegrator, NRCSampler, TrainingPaths, VertexRecords
from .path_reference import render_reference_paths
from .path_tree import PathTreeIntegrator
from .path_wavefront import PathTracer
from .stats import RenderStats

__all__ = ["CachedIntegrator", "NRCSampler", "PathTracer", "PathTreeIntegrator", "RenderStats", "TrainingPaths",
           "VertexRecords", "render_reference_paths"]
