# Feature lines through a rough GGX reflection and through glass (LLaT S1.1, S1.4): auxiliary
# paths follow the base path's microfacet half-vector (parallel transport in the view-oriented
# frame) on the rough metal floor, and its refraction branch through the glass sphere, so the
# outlines of the boxes appear blurred in the glossy floor and distorted behind the glass.
description: Outlines seen in a rough GGX metal floor and through a glass sphere.
scene:
  type: scene
  integrator: {type: path, max_depth: 8}
  sensor:
    type: perspective
    fov: 38
    to_world: {lookat: {origin: [0, 1.1, 4.5], target: [0, 0.1, 0], up: [0, 1, 0]}}
    film: {type: hdrfilm, width: 320, height: 240}
  floor:
    type: rectangle
    to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 5}]
    bsdf: {type: roughconductor, material: Al, alpha: 0.12, distribution: ggx}
  back:
    type: rectangle
    to_world: [{translate: [0, 1.0, -2.0]}, {scale: [5, 3, 1]}]
    bsdf: {type: diffuse, reflectance: [0.7, 0.7, 0.68]}
  glass:
    type: sphere
    center: [0.0, 0.05, 1.0]
    radius: 0.55
    bsdf: {type: dielectric, int_ior: 1.5}
  box-left:
    type: cube
    to_world: [{translate: [-0.9, -0.1, -0.4]}, {rotate: {axis: [0, 1, 0], angle: 25}}, {scale: 0.4}]
    bsdf: {type: diffuse, reflectance: [0.8, 0.3, 0.2]}
  box-right:
    type: cube
    to_world: [{translate: [0.8, -0.2, -0.6]}, {rotate: {axis: [0, 1, 0], angle: -20}}, {scale: 0.3}]
    bsdf: {type: diffuse, reflectance: [0.2, 0.5, 0.8]}
  # A point light and a sky (no area light: fewer caustic fireflies through the glass and the floor).
  sun:
    type: point
    position: [1.5, 3.0, 3.0]
    intensity: [18, 17, 16]
  sky:
    type: constant
    radiance: [0.45, 0.48, 0.55]
lines:
  n_aux: 16
  types:
    - name: outline
      metric: depth
      stencil: {type: disk, radius: 2.0}
      comparisons: 16
      depths: [0, 1, 2, 3]
      appearance: {type: constant, colour: [0.0, 0.0, 0.0]}
render: {spp: 64}
