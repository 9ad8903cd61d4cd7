"""One set of auxiliary frames for every line style of a run (supplemental S1.4).

All line styles (material-bound ones and the global dictionary) share one auxiliary set: the
disk of the largest stencil at the render's resolution, the largest ``n_aux``, frames down to
the deepest depth any type detects at. They must agree on the method and the pruning angle.
"""

from __future__ import annotations

from ..errors import ConfigError
from ..integrators.batch import Blocks
from .frames import AuxFrames


def aux_blocks(owner, styles) -> Blocks:
    """The per-path blocks of integrator ``owner`` for the vertex-test ``styles`` that read
    ``aux_frame`` (each a :class:`~nlnrc_style.lines.style.FeatureLines`, configured here)."""
    width = owner.scene.width
    for key in ("method", "prune_normal_deg"):
        values = {getattr(s.p, key) for s in styles}
        if len(values) > 1:
            raise ConfigError(f"line styles {', '.join(s.label for s in styles)} disagree on {key} "
                              f"({', '.join(map(str, sorted(values)))}): they share one auxiliary set", key)
    n_aux = max(s.p.n_aux for s in styles)
    radius = max(s.stencil_radius(width) for s in styles)
    for s in styles:
        s.configure(width, n_aux, radius)
    deepest = [s for s in styles if s.max_depth > 0]

    def fired(view, depth):
        out = deepest[0].fired_vs_base(view, depth)
        for s in deepest[1:]:
            out |= s.fired_vs_base(view, depth)
        return out

    metrics = {t.metric for s in styles for t in s.p.types}
    shadow = {d for s in styles for t in s.p.types if t.metric == "shadow" for d in t.depths}
    spec = AuxFrames(owner, n_aux, radius, max(s.max_depth for s in styles), styles[0].p.method,
                     styles[0].p.prune_normal_deg, fired if deepest else None, metrics, shadow)
    return Blocks(spec)
