"""Style functions (SRE) and their estimators."""

from ..lines import style as _lines  # noqa: F401  (registers feature_lines)
from . import library, tone  # noqa: F401  (register the library and the image-space tone styles)
from .base import THETA_FIELDS, Style, Theta, luminance, make_style, register, style_types

__all__ = ["THETA_FIELDS", "Style", "Theta", "luminance", "make_style", "register", "style_types"]
