"""Which vertices a binding styles (nlnrc_style.styles.binding.StyleSet)."""

import numpy as np
from conftest import cornell

from nlnrc_style.styles import make_style
from nlnrc_style.styles.binding import UNSTYLED, BindingSpec, StyleSet


def _styleset(scene, bindings, global_style=None):
    styles = {"cel": make_style({"type": "cel", "thresholds": [0.5], "levels": [0.1, 0.8]}, "styles.cel", "cel"),
              "g": make_style({"type": "gamma", "gamma": 2.2}, "styles.g", "g")}
    return StyleSet(scene, styles, [BindingSpec(**b) for b in bindings], global_style)


def _resolve(ss, scene, name):
    s = [sh.name for sh in scene.shapes].index(name)
    return int(ss.resolve(np.array([scene.shapes[s].material]), np.array([s]), 1, None)[0])


def test_bsdf_binding_does_not_style_an_emitter_sharing_the_bsdf(cornell_dict):
    """The Cornell box light uses BSDF `white`; a binding on `white` styles the walls, not the light."""
    s = cornell(cornell_dict)
    ss = _styleset(s, [{"bsdf": "white", "style": "cel"}])
    assert _resolve(ss, s, "floor") == ss.names.index("cel")
    assert _resolve(ss, s, "light") == UNSTYLED
    # The global style still reaches it, and a shape binding styles it explicitly.
    ss = _styleset(s, [{"bsdf": "white", "style": "cel"}], global_style="g")
    assert _resolve(ss, s, "light") == ss.names.index("g")
    assert _resolve(ss, s, "floor") == ss.names.index("cel")
    ss = _styleset(s, [{"bsdf": "white", "style": "cel"}, {"shape": "light", "style": "cel"}])
    assert _resolve(ss, s, "light") == ss.names.index("cel")
    # A disabling BSDF binding does not disable the branch at the light either.
    ss = _styleset(s, [{"bsdf": "white", "style": "cel", "then": "disable"}])
    light = [sh.name for sh in s.shapes].index("light")
    flags = ss.update_flags(np.array([s.shapes[light].material]), np.array([light]), np.zeros(1, np.int64))
    assert flags[0] == 0
