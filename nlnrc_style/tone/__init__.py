"""Image-space tone (supplemental S2): lifting path vertices to image coordinates.

* :mod:`.params` - the run config's ``tone:`` section (anchors, search, fit);
* :mod:`.anchors` - the prepass of mirror-anchor projection paths and the prefix tree that
  stores them (:class:`~.anchors.AnchorCache`);
* :mod:`.lift` - :class:`~.lift.Lifter`: the lifted coordinate ``lifted_s`` of theta at any
  vertex (closed form, local fit from anchors, fallbacks).

The numerical kernels are in :mod:`nlnrc_style.kernels.tone_kernels` (search) and
:mod:`nlnrc_style.kernels.tone_fit` (MLS and the other local fits).
"""
