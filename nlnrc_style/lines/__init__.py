"""Feature lines (Lifting Lines and Tone, supplemental S1) as a style of the SRE.

* ``transport``: event-preserving continuation of auxiliary paths (half-vector, delta branch,
  minimal rotation);
* ``stencil``: image-space stencils, stratified offsets, sample counts from blend weights;
* ``layout``: the fields of an auxiliary frame and a view of frames for styles;
* ``frames``: the auxiliary frames as per-path blocks of the path engine (they trace);
* ``metrics``: the line metrics of a pair of candidates;
* ``style``: the ``feature_lines`` vertex test and its line dictionary;
* ``setup``: one auxiliary set for every line style of a run.

The compiled parts are in :mod:`nlnrc_style.kernels.line_kernels`. The submodules are imported
explicitly; this file imports nothing so that it can never take part in an import cycle.
"""
