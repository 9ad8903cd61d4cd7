# A feature-line dictionary (LLaT S1.4-S1.5): several line types with their own metrics,
# stencils, counts and colours share one auxiliary set (the disk of the largest stencil), front
# to back. Object outlines are thick and black (shape ids, a square stencil for sharp corners),
# silhouettes within one object are red (depth jumps), creases are thin blue (normal turns,
# a target blend weight instead of a count), and the edges of the light are yellow (radiance).
description: Four line types in one dictionary on the Cornell box, each with its own stencil and colour.
scene: cornell-box
lines:
  n_aux: 16
  reference_width: 256
  order: front_to_back
  types:
    - name: outline
      metric: shape
      stencil: {type: square, half_width: 2.5}
      comparisons: 16
      appearance: {type: constant, colour: [0.0, 0.0, 0.0]}
    - name: silhouette
      metric: depth
      stencil: {type: disk, radius: 2.0}
      comparisons: 16
      appearance: {type: constant, colour: [0.7, 0.05, 0.05]}
    - name: crease
      metric: normal
      threshold: 10.0
      min_difference: 30.0
      stencil: {type: radial, radius: 1.5, profile: [[0.0, 1.0], [0.6, 1.0], [1.0, 0.0]]}
      blend_weight: 0.02
      appearance: {type: constant, colour: [0.1, 0.2, 0.8]}
    - name: light-edge
      metric: radiance
      threshold: 0.5
      min_difference: 1.0
      stencil: {type: disk, radius: 2.0}
      comparisons: 16
      appearance: {type: emitter, colour: [1.0, 0.85, 0.2], strength: 3.0}
render: {spp: 32, width: 256, height: 256}
