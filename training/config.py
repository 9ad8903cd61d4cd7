"""Typed settings of the cached side: cache, training, cached render, comparison.

They live in the run config next to ``scene`` / ``styles`` / ``exact``; the renderer keeps them
opaque and this module validates them (unknown keys and bad values fail with the dotted key).
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from nlnrc_style.run_config import RunConfig
from nlnrc_style.styles.base import pydantic_error


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CacheConfig(_Model):
    """Network, encodings, loss and optimiser in tiny-cuda-nn's JSON schema."""

    #: Full encoding (Composite over all inputs); default: built from the feature spec.
    encoding: dict[str, Any] | None = None
    #: Per-input encoding overrides, e.g. ``{position: {otype: HashGrid, n_levels: 8}}``.
    encodings: dict[str, dict[str, Any]] = Field(default_factory=dict)
    network: dict[str, Any] | None = None
    loss: dict[str, Any] | None = None
    optimizer: dict[str, Any] | None = None
    #: Predict Le + max(albedo, 0.05) * network (NRC's reflectance factorization) instead of I.
    factorize: bool = True
    seed: int = 0


class TrainingConfig(_Model):
    """NL-NRC self-training."""

    #: Iterations: each traces paths, builds targets, and takes ``batches_per_iter`` steps.
    iterations: int = Field(100, ge=1)
    paths_per_iter: int = Field(8192, ge=1)
    batch_size: int = Field(8192, ge=1)
    batches_per_iter: int = Field(4, ge=1)
    #: Target mixing along the path: 0 = NL-NRC's one-step bootstrap (the cache at the next
    #: vertex), 1 = NRC's radiance summed along the path up to the next styled vertex.
    td_lambda: float = Field(0.0, ge=0.0, le=1.0)
    #: Save a checkpoint every K iterations (and at the end).
    checkpoint_every: int = Field(50, ge=1)
    seed: int = 0
    #: Torch threads (the machine has 2 cores).
    threads: int = Field(2, ge=1)


class CachedConfig(_Model):
    """The cached render."""

    #: One-bounce samples at the first rough vertex; 0 queries the cache at that vertex itself
    #: (no noise inside the style, so no mollification; NL-NRC without final gather).
    gather: int = Field(16, ge=0)
    #: bfloat16 inference (needs AVX512-BF16 / AMX).
    bfloat16: bool = False


class CompareConfig(_Model):
    """``nlnrc-style compare``: reference, exact budgets, cached training budgets."""

    #: Reference: an EXR path, or an exact render with these spp and inner samples.
    reference_exr: str | None = None
    reference_spp: int = Field(64, ge=1)
    reference_inner_samples: list[int] | None = None
    #: Exact renders at these spp (with the run config's ``exact`` settings).
    exact_spp: list[int] = Field(default_factory=lambda: [1, 2, 4, 8])
    #: One exact curve per entry (inner samples per depth, like ``exact.inner_samples``); the
    #: cached render is compared with the best of them at equal time. Default: ``exact``'s.
    exact_inner_samples: list[list[int]] | None = None

    @field_validator("reference_inner_samples")
    @classmethod
    def _counts(cls, v):
        if v is not None and (not v or any(n < 1 for n in v)):
            raise ValueError("needs one or more counts, each >= 1")
        return v

    @field_validator("exact_inner_samples")
    @classmethod
    def _curves(cls, v):
        if v is not None and (not v or any(not c or any(n < 1 for n in c) for c in v)):
            raise ValueError("needs one or more settings, each one or more counts >= 1, e.g. [[16], [64]]")
        return v
    #: Cached renders after these training iterations.
    train_iterations: list[int] = Field(default_factory=lambda: [10, 25, 50, 100])
    #: spp of each cached render.
    cached_spp: int = Field(4, ge=1)


class CachedSide(BaseModel):
    cache: CacheConfig
    training: TrainingConfig
    cached: CachedConfig
    compare: CompareConfig


def parse_cached_side(cfg: RunConfig, source: str) -> CachedSide:
    out = {}
    for name, model in (("cache", CacheConfig), ("training", TrainingConfig), ("cached", CachedConfig),
                        ("compare", CompareConfig)):
        try:
            out[name] = model(**getattr(cfg, name))
        except ValidationError as e:
            err = e.errors()[0]
            raise pydantic_error(e, name, model if len(err["loc"]) == 1 else None).with_source(source) from None
    return CachedSide(**out)
