# Shadow lines (LLaT S1.4: next-event estimation extends the auxiliary paths too): each auxiliary
# path connects its own vertex to the light point of the base's light sample, and a pair of
# candidates of which one is lit and the other is not straddles a shadow edge. A sphere and a box
# on a floor under a small spot of sun: the edges of their cast shadows are drawn in dark blue, on
# the lit side, beside black outlines; the same lines are seen in the mirror behind (depth 1).
description: Shadow-edge lines (light connections of the auxiliary paths) with outlines, seen directly and in a mirror.
scene:
  type: scene
  integrator: {type: path, max_depth: 5}
  sensor:
    type: perspective
    fov: 40
    to_world: {lookat: {origin: [0.9, 1.8, 5.6], target: [0.1, 0.0, -0.2], up: [0, 1, 0]}}
    film: {type: hdrfilm, width: 320, height: 240}
  floor:
    type: rectangle
    to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 5}]
    bsdf: {type: diffuse, reflectance: [0.8, 0.76, 0.68]}
  mirror:
    type: rectangle
    to_world: [{translate: [0, 0.6, -1.6]}, {scale: [2.2, 1.1, 1]}]
    bsdf: {type: conductor}
  ball:
    type: sphere
    center: [-0.7, 0.0, 0.3]
    radius: 0.5
    bsdf: {type: diffuse, reflectance: [0.75, 0.3, 0.2]}
  box:
    type: cube
    to_world: [{translate: [0.7, -0.15, 0.5]}, {rotate: {axis: [0, 1, 0], angle: 35}}, {scale: 0.35}]
    bsdf: {type: diffuse, reflectance: [0.25, 0.45, 0.75]}
  sun:
    type: point
    position: [1.5, 4.0, 2.5]
    intensity: [30, 29, 27]
  sky:
    type: constant
    radiance: [0.3, 0.33, 0.4]
lines:
  n_aux: 16
  reference_width: 320
  types:
    - name: outline
      metric: depth
      stencil: {type: disk, radius: 1.5}
      comparisons: 16
      depths: [0, 1]
      appearance: {type: constant, colour: [0.0, 0.0, 0.0]}
    - name: shadow-edge
      metric: shadow
      stencil: {type: disk, radius: 2.0}
      comparisons: 16
      depths: [0, 1]
      appearance: {type: constant, colour: [0.0, 0.02, 0.25]}
render: {spp: 16, width: 320, height: 240}
