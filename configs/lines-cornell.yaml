# Feature lines (LLaT supplemental S1) on the Cornell box: silhouettes (depth jumps and
# visibility), object outlines (shape ids) and creases (normal turns), one dictionary.
description: Cornell box with silhouette, outline and crease lines; plain render (lines are linear blends).
scene: cornell-box
lines:
  n_aux: 16
  reference_width: 256     # stencil sizes in pixels at 256 wide (scaled to the render's width)
  types:
    - name: silhouette
      metric: depth
      stencil: {type: disk, radius: 2.0}
      comparisons: 16
      appearance: {type: constant, colour: [0.0, 0.0, 0.0]}
    - name: crease
      metric: normal
      threshold: 10.0
      min_difference: 30.0
      stencil: {type: disk, radius: 1.5}
      comparisons: 16
      appearance: {type: constant, colour: [0.05, 0.05, 0.2]}
render: {spp: 16, width: 256, height: 256}
