"""Typed settings of the cached side: cache, training, cached render, comparison.

They live in the run config next to ``scene`` / ``styles`` / ``exact``; the renderer keeps them
opaque and this module validates them (unknown keys and bad values fail with the dotted key).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from nlnrc_style.errors import ConfigError, pydantic_error
from nlnrc_style.run_config import RunConfig


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


# -- the tiny-cuda-nn dicts of ``cache``, field by field (a NaN or negative learning rate, a zero
# layer width... fail here in one line, before any work, instead of as a torch traceback) ----------
def _f(default, **kw):
    return Field(default, allow_inf_nan=False, **kw)


class _Tcnn(_Model):
    otype: str


class AdamSchema(_Tcnn):
    otype: Literal["Adam"]
    learning_rate: float = _f(1e-3, gt=0.0)
    beta1: float = _f(0.9, ge=0.0, lt=1.0)
    beta2: float = _f(0.99, ge=0.0, lt=1.0)
    epsilon: float = _f(1e-8, gt=0.0)
    l2_reg: float = _f(0.0, ge=0.0)


class ExponentialDecaySchema(_Tcnn):
    otype: Literal["ExponentialDecay"]
    decay_start: int = Field(0, ge=0)
    decay_interval: int = Field(50, ge=1)
    decay_base: float = _f(0.995, gt=0.0, le=1.0)
    nested: dict[str, Any] | None = None


class EMASchema(_Tcnn):
    otype: Literal["EMA"]
    decay: float = _f(0.95, ge=0.0, lt=1.0)
    nested: dict[str, Any] | None = None


class NetworkSchema(_Tcnn):
    otype: Literal["FullyFusedMLP", "CutlassMLP", "MLP"] = "FullyFusedMLP"
    n_neurons: int = Field(64, ge=1, le=4096)
    n_hidden_layers: int = Field(4, ge=0, le=64)
    activation: Literal["ReLU", "LeakyReLU", "Sigmoid", "Tanh"] = "ReLU"
    output_activation: Literal["None", "ReLU", "LeakyReLU", "Sigmoid", "Tanh"] | None = "None"


class LossSchema(_Tcnn):
    otype: Literal["RelativeL2", "RelativeL2Luminance", "L2"] = "RelativeL2"


class _EncodingSchema(_Tcnn):
    #: In a Composite's nested list: how many inputs this encoding takes.
    n_dims_to_encode: int | None = Field(None, ge=1)


class IdentitySchema(_EncodingSchema):
    otype: Literal["Identity"]
    scale: float = _f(1.0)
    offset: float = _f(0.0)


class FrequencySchema(_EncodingSchema):
    otype: Literal["Frequency", "TriangleWave"]
    n_frequencies: int = Field(12, ge=1, le=32)


class OneBlobSchema(_EncodingSchema):
    otype: Literal["OneBlob"]
    n_bins: int = Field(16, ge=1, le=1024)


class HashGridSchema(_EncodingSchema):
    otype: Literal["HashGrid", "Grid"]
    n_levels: int = Field(8, ge=1, le=32)
    n_features_per_level: int = Field(2, ge=1, le=16)
    log2_hashmap_size: int = Field(15, ge=1, le=26)
    base_resolution: int = Field(8, ge=1)
    per_level_scale: float = _f(2.0, ge=1.0)


class CompositeSchema(_EncodingSchema):
    otype: Literal["Composite"]
    nested: list[dict[str, Any]] = Field(min_length=1)


_OPTIMIZERS = {"Adam": AdamSchema, "ExponentialDecay": ExponentialDecaySchema, "EMA": EMASchema}
_ENCODINGS = {"Identity": IdentitySchema, "Frequency": FrequencySchema, "TriangleWave": FrequencySchema,
              "OneBlob": OneBlobSchema, "HashGrid": HashGridSchema, "Grid": HashGridSchema,
              "Composite": CompositeSchema}


def _check(d: Any, key: str, schemas: dict[str, type[_Tcnn]] | type[_Tcnn], what: str) -> _Tcnn:
    """Validate one tiny-cuda-nn dict (by its ``otype`` when ``schemas`` is a dict); a ConfigError
    with the dotted key otherwise."""
    if not isinstance(d, dict):
        raise ConfigError(f"expected a mapping with 'otype', got {d!r}", key)
    if isinstance(schemas, dict):
        t = d.get("otype")
        if t not in schemas:
            raise ConfigError(f"unknown {what} otype {t!r} (allowed: {', '.join(schemas)})", key + ".otype")
        schema = schemas[t]
    else:
        schema = schemas
    try:
        return schema(**d)
    except ValidationError as e:
        raise pydantic_error(e, key, schema) from None


def check_cache_dicts(c: "CacheConfig") -> None:
    """Every optimiser, encoding, network and loss field of ``cache`` (tiny-cuda-nn's schema)."""
    if c.optimizer is not None:
        cur, key = c.optimizer, "cache.optimizer"
        while True:
            o = _check(cur, key, _OPTIMIZERS, "optimizer")
            if getattr(o, "nested", None) is None:
                break
            cur, key = o.nested, key + ".nested"
    if c.network is not None:
        _check(c.network, "cache.network", NetworkSchema, "network")
    if c.loss is not None:
        _check(c.loss, "cache.loss", LossSchema, "loss")

    def encoding(d, key):
        e = _check(d, key, _ENCODINGS, "encoding")
        if isinstance(e, CompositeSchema):
            for i, n in enumerate(e.nested):
                sub = encoding(n, f"{key}.nested[{i}]")
                if sub.n_dims_to_encode is None:
                    raise ConfigError("every nested encoding needs 'n_dims_to_encode'", f"{key}.nested[{i}]")
        return e

    if c.encoding is not None:
        encoding(c.encoding, "cache.encoding")
    for name, d in c.encodings.items():
        encoding(d, f"cache.encodings.{name}")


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
    #: Learn R = I - Le - E[D] instead of I: what the vertex's emission and its light sampling D
    #: leave (the light that arrives by more than one bounce, and the BSDF-sampled share of the
    #: direct light). The cached render adds Le and ``cached.direct_samples`` light samples where
    #: it queries, so the cache's error weighs on R alone.
    split_direct: bool = False
    seed: int = Field(0, ge=0)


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
    #: Iterations over which lambda falls linearly from ``td_lambda`` to 0 (0: constant). Early
    #: on the summed radiance carries the multi-bounce light the young cache lacks; later the
    #: bootstrapped target's lower noise counts more.
    td_lambda_iterations: int = Field(0, ge=0)
    #: Smooth vertices (roughness <= 0.05: glass, mirrors), where the cached render never asks
    #: the cache but traces on: a target whose next vertex is an unstyled smooth one takes that
    #: vertex's own target (the path followed through it, lambda 1 there) instead of the cache's
    #: guess of a view-dependent delta response, and unstyled smooth vertices are not drawn into
    #: training batches unless the cached render queries them (after a gather).
    through_smooth: bool = True
    #: Vertices of the kind the cached render queries (its first rough vertices, or the ones
    #: after them with a gather) are drawn into training batches this many times as often;
    #: ``auto``: as often as gives them half of the draws (``training/plan.py``).
    query_boost: Literal["auto"] | Annotated[float, Field(ge=1.0)] = "auto"
    #: Training vertices are drawn in proportion to 1 + sensitivity_boost x min(s, 10), s the
    #: style's sensitivity to an error in I (NRCSampler.sensitivity: 0 inside a cel band, large
    #: at its edges, 1 for an unstyled vertex); 0 draws uniformly.
    sensitivity_boost: float = Field(0.0, ge=0.0)
    #: Save a checkpoint every K iterations (and at the end).
    checkpoint_every: int = Field(50, ge=1)
    seed: int = Field(0, ge=0)
    #: Torch threads (the machine has 2 cores).
    threads: int = Field(2, ge=1)


class CachedConfig(_Model):
    """The cached render."""

    #: One-bounce samples at the first rough vertex; 0 queries the cache at that vertex itself
    #: (no noise inside the style, so no mollification; NL-NRC without final gather).
    gather: int = Field(16, ge=0)
    #: One-bounce samples at glossy rough vertices (roughness <= 0.5, or a specular coat over a
    #: diffuse base) where this exceeds ``gather``: the cache is queried one bounce later there.
    #: ``auto``: 8 where a styled glossy material is seen, else 0 (``training/plan.py``).
    gather_glossy: Literal["auto"] | Annotated[int, Field(ge=0)] = "auto"
    #: Light samples at a vertex where a ``cache.split_direct`` cache is queried (gather 0).
    direct_samples: int = Field(16, ge=1)
    #: bfloat16 inference (needs AVX512-BF16 / AMX).
    bfloat16: bool = False


class CompareConfig(_Model):
    """``nlnrc-style compare``: reference, exact budgets, cached training budgets."""

    #: Reference: an EXR path (or a list of references of this config with different seeds,
    #: averaged; their spread estimates the reference's own error), or an exact render with
    #: these spp and inner samples.
    reference_exr: str | list[str] | None = None
    reference_spp: int = Field(64, ge=1)
    reference_inner_samples: list[int] | None = None
    #: Take the reference's pixel noise out with a control variate: a cache trained for it
    #: (``control_iterations``, its own seeds) rendered at the reference's camera samples and at
    #: ``control_spp`` others (training/reference_control.py). The result is written as
    #: ``reference-controlled.exr``, reusable as ``reference_exr``.
    reference_control: bool = False
    control_iterations: int = Field(800, ge=1)
    control_spp: int = Field(1024, ge=1)
    #: Exact renders at these spp (with the run config's ``exact`` settings).
    exact_spp: list[int] = Field(default_factory=lambda: [1, 2, 4, 8])
    #: One exact curve per entry (inner samples per depth, like ``exact.inner_samples``); the
    #: cached render is compared with the best of them at equal time. Default: ``exact``'s.
    exact_inner_samples: list[list[int]] | None = None

    @field_validator("reference_exr")
    @classmethod
    def _refs(cls, v):
        if isinstance(v, list) and not v:
            raise ValueError("needs one or more EXR paths")
        return v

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
    try:
        check_cache_dicts(out["cache"])
    except ConfigError as e:
        raise e.with_source(source) from None
    return CachedSide(**out)
