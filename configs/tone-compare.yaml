# Exact vs cached with image-space tone (LLaT S2 with NL-NRC, S1.5): halftone dots on the ball
# and box of tone-halftone-mirror-glass, seen directly, in the planar mirror and through glass,
# at 96x72. The dots are applied to the cache's prediction of I with the lifted coordinate
# computed geometrically (the cache gets lifted_s as an input because a style reads it).
# `nlnrc-style compare configs/tone-compare.yaml` runs the reference, two exact curves and the
# cached budgets (a few minutes).
description: Halftone through a mirror and glass, exact against cached, at 96x72.
scene:
  type: scene
  integrator: {type: path, max_depth: 6}
  sensor:
    type: perspective
    fov: 40
    to_world: {lookat: {origin: [1.2, 1.2, 5.0], target: [0.0, 0.1, -0.4], up: [0, 1, 0]}}
    film: {type: hdrfilm, width: 96, height: 72}
  floor:
    type: rectangle
    to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 6}]
    bsdf: {type: diffuse, reflectance: [0.75, 0.73, 0.68]}
  mirror:
    type: rectangle
    to_world: [{translate: [0, 0.7, -1.4]}, {scale: [2.2, 1.2, 1]}]
    bsdf: {type: conductor}
  ball:
    type: sphere
    center: [-0.8, 0.0, -0.2]
    radius: 0.5
    bsdf: {type: diffuse, reflectance: [0.85, 0.35, 0.25]}
  box:
    type: cube
    to_world: [{translate: [0.55, -0.15, -0.1]}, {rotate: {axis: [0, 1, 0], angle: 30}}, {scale: 0.35}]
    bsdf: {type: diffuse, reflectance: [0.3, 0.5, 0.85]}
  glass:
    type: sphere
    center: [0.6, 0.05, 1.3]
    radius: 0.45
    bsdf: {type: dielectric, int_ior: 1.5}
  sun:
    type: point
    position: [3.0, 4.5, 3.5]
    intensity: [40, 38, 36]
  sky:
    type: constant
    radiance: [0.3, 0.33, 0.38]
styles:
  dots:
    type: image_halftone
    scale: 0.6
    period: 3
    reference_width: 96
    angle_deg: 45
    ink: [0.05, 0.03, 0.08]
bindings:
  - {shape: ball, style: dots}
  - {shape: box, style: dots}
tone:
  max_depth: 5
exact:
  inner_samples: [4, 1]
render: {spp: 4}
cache:
  encodings:
    position: {otype: HashGrid, n_levels: 8, n_features_per_level: 2, log2_hashmap_size: 14, base_resolution: 4,
               per_level_scale: 1.6}
  network: {otype: FullyFusedMLP, activation: ReLU, output_activation: None, n_neurons: 64, n_hidden_layers: 2}
  optimizer:
    otype: EMA
    decay: 0.99
    nested:
      otype: ExponentialDecay
      decay_interval: 50
      decay_base: 0.99
      nested: {otype: Adam, learning_rate: 0.005, beta1: 0.9, beta2: 0.99, epsilon: 1.0e-8}
training: {iterations: 100, paths_per_iter: 8192, batch_size: 8192, batches_per_iter: 4, checkpoint_every: 50}
cached: {gather: 0}
compare:
  reference_spp: 256
  # N_d per styled depth, the last repeating: [64] would branch 64 ways at every depth (64^3
  # paths where the ball and the box see each other); [64, 16, 1] keeps the reference cheap.
  reference_inner_samples: [64, 16, 1]
  exact_spp: [1, 4, 16, 64]
  exact_inner_samples: [[4, 1], [16, 4, 1]]
  train_iterations: [50, 100]
  cached_spp: 8
