# Feature lines in reflections (LLaT S1.4-S1.5): a sphere and a box, seen directly, in a planar
# mirror behind them and in a mirror ball beside them. Lines are detected at depths 0-2; the
# auxiliary paths follow the base path through each mirror (delta events keep their branch), so
# the outlines stay thin and correct in the reflections.
description: Silhouette and crease lines on a sphere and a box, and their reflections in a planar and a curved mirror.
scene:
  type: scene
  integrator: {type: path, max_depth: 6}
  sensor:
    type: perspective
    fov: 40
    to_world: {lookat: {origin: [0.9, 1.4, 5.6], target: [0.1, 0.1, -0.2], up: [0, 1, 0]}}
    film: {type: hdrfilm, width: 320, height: 240}
  floor:
    type: rectangle
    to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 5}]
    bsdf: {type: diffuse, reflectance: [0.75, 0.72, 0.65]}
  mirror:
    type: rectangle
    to_world: [{translate: [0, 0.6, -1.2]}, {scale: [1.8, 1.1, 1]}]
    bsdf: {type: conductor}
  mirror-ball:
    type: sphere
    center: [1.25, 0.0, 0.2]
    radius: 0.5
    bsdf: {type: conductor}
  ball:
    type: sphere
    center: [-0.7, 0.0, 0.3]
    radius: 0.5
    bsdf: {type: diffuse, reflectance: [0.75, 0.25, 0.2]}
  box:
    type: cube
    to_world: [{translate: [0.15, -0.15, 0.6]}, {rotate: {axis: [0, 1, 0], angle: 35}}, {scale: 0.35}]
    bsdf: {type: diffuse, reflectance: [0.25, 0.45, 0.75]}
  sun:
    type: point
    position: [2.0, 4.0, 3.0]
    intensity: [30, 29, 27]
  sky:
    type: constant
    radiance: [0.35, 0.38, 0.45]
lines:
  n_aux: 16
  types:
    - name: outline
      metric: depth
      stencil: {type: disk, radius: 2.0}
      comparisons: 16
      depths: [0, 1, 2]
      appearance: {type: constant, colour: [0.02, 0.02, 0.02]}
    - name: crease
      metric: normal
      threshold: 10.0
      min_difference: 30.0
      stencil: {type: disk, radius: 1.5}
      comparisons: 12
      depths: [0, 1, 2]
      appearance: {type: constant, colour: [0.02, 0.02, 0.02]}
render: {spp: 32}
