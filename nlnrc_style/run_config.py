"""Typed run configs (ARCHITECTURE decision 2): scene, styles, bindings, exact-estimator settings.

A run config is YAML with a top-level ``scene`` (a path relative to the config, a built-in name,
or an inline Mitsuba-style dict). Unknown keys and bad values fail with the file, the dotted key,
the value and what is allowed. ``--set a.b=c`` overrides any key before validation.
"""

from __future__ import annotations

import os
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .config_paths import resolve_config_path
from .errors import ConfigError, pydantic_error
from .scene.loader import read_config_file
from .tone.params import ToneConfig


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class BindingConfig(_Model):
    """Bind a style to every vertex of a BSDF (``bsdf``) or of a shape (``shape``, which wins)."""

    style: str
    bsdf: str | None = None
    shape: str | None = None
    #: Leave the camera vertex unstyled (NL-NRC's no_first_hit_stylization).
    skip_first_hit: bool = False
    #: Path state this vertex writes for the later vertices of its branch.
    then: Literal["disable", "enable", "switch"] | None = None
    #: Style used by later vertices when ``then: switch``.
    switch: str | None = None

    @model_validator(mode="after")
    def _one_target(self):
        if (self.bsdf is None) == (self.shape is None):
            raise ValueError("give exactly one of 'bsdf' or 'shape'")
        if (self.then == "switch") != (self.switch is not None):
            raise ValueError("'switch' goes with 'then: switch'")
        return self


class ChebyshevConfig(_Model):
    degree: int = Field(8, ge=1, le=40)
    lo: float = 0.0
    hi: float = 2.0


class PowerSeriesConfig(_Model):
    q: float = Field(0.6, gt=0, lt=1)
    oversample: int = Field(2, ge=1)
    pilot: int = Field(2, ge=1)
    floor: float = Field(1e-3, gt=0)
    #: Guard: a node whose series samples' mean m has |m - b| >= radius * b (at or past the
    #: series' radius of convergence about the pilot b) falls back to direct application.
    radius: float = Field(0.9, gt=0, le=1)


class ExactConfig(_Model):
    """The SRE path tree ("exact" mode)."""

    #: Estimator of g(E[X]) at styled vertices.
    estimator: Literal["direct", "chebyshev", "power_series"] = "direct"
    #: Inner samples N_d per depth d of the styled vertex; the last entry repeats.
    inner_samples: list[int] = Field(default_factory=lambda: [16, 4, 1])
    chebyshev: ChebyshevConfig = Field(default_factory=ChebyshevConfig)
    power_series: PowerSeriesConfig = Field(default_factory=PowerSeriesConfig)
    #: Apply the emitter's style to radiance reached by light sampling (NL-NRC's rule).
    stylize_emitters: bool = True

    @field_validator("inner_samples")
    @classmethod
    def _positive(cls, v):
        if not v or any(n < 1 for n in v):
            raise ValueError("needs one or more counts, each >= 1")
        return v

    def n_at(self, depth: int) -> int:
        return self.inner_samples[min(depth, len(self.inner_samples) - 1)]


class RenderConfig(_Model):
    spp: int | None = Field(None, ge=1)
    seed: int = Field(0, ge=0)
    width: int | None = Field(None, ge=1, le=16384)
    height: int | None = Field(None, ge=1, le=16384)


class RunConfig(_Model):
    """One experiment."""

    #: Scene file (relative to this config), built-in name, or inline scene dict.
    scene: str | dict[str, Any]
    #: Style objects by name: ``{type: cel, ...}``.
    styles: dict[str, dict[str, Any]] = Field(default_factory=dict)
    bindings: list[BindingConfig] = Field(default_factory=list)
    #: Style applied to every vertex without a binding.
    global_style: str | None = None
    #: The global feature-line dictionary: a ``feature_lines`` style's parameters (``types``,
    #: ``order``, ``n_aux``, ``method``, ...) tested at every vertex; validated by that style.
    lines: dict[str, Any] | None = None
    #: Image-space tone (S2): the anchor prepass and the inversion behind theta's ``lifted_s``.
    tone: ToneConfig = Field(default_factory=ToneConfig)
    exact: ExactConfig = Field(default_factory=ExactConfig)
    render: RenderConfig = Field(default_factory=RenderConfig)
    #: Neural cache, training, cached-render and comparison settings: validated by ``training``.
    cache: dict[str, Any] = Field(default_factory=dict)
    training: dict[str, Any] = Field(default_factory=dict)
    cached: dict[str, Any] = Field(default_factory=dict)
    compare: dict[str, Any] = Field(default_factory=dict)
    #: Free text.
    description: str = ""


def is_run_config(d: dict) -> bool:
    return "scene" in d and d.get("type") != "scene"


def parse_run_config(d: dict, source: str = "<dict>") -> RunConfig:
    try:
        return RunConfig(**d)
    except ValidationError as e:
        err = e.errors()[0]
        model = RunConfig if len(err["loc"]) == 1 else None
        raise pydantic_error(e, "", model).with_source(source) from None
    except TypeError as e:
        raise ConfigError(str(e), source=source) from None


def resolve_scene_ref(cfg: RunConfig, config_path: str, defines: dict | None = None,
                      permissive: bool = False) -> tuple[dict, str, str]:
    """The scene dict, its source name and base directory for relative mesh paths (``defines``,
    ``permissive``: how a Mitsuba XML scene is read)."""

    if isinstance(cfg.scene, dict):
        return cfg.scene, config_path, os.path.dirname(os.path.abspath(config_path))
    cand = os.path.join(os.path.dirname(os.path.abspath(config_path)), cfg.scene)
    path = cand if os.path.isfile(cand) else resolve_config_path(cfg.scene)
    return read_config_file(path, defines, permissive), path, os.path.dirname(os.path.abspath(path))
