# Exact vs cached with feature lines and a nonlinear material style: cel shading at the first
# hit of the Cornell box's walls and boxes, and a silhouette/crease line dictionary on top.
# Lines are found geometrically, outside the network, in both modes (ARCHITECTURE decision 6):
# the cached side's error is the cel-shaded radiance's, the lines are the same as exact's.
description: Cel-shaded Cornell box with outlines, for exact vs cached (128x128).
scene: cornell-box
styles:
  cel: {type: cel, thresholds: [0.15, 0.5], levels: [0.05, 0.3, 0.8]}
bindings:
  - {bsdf: white, style: cel, then: disable}
  - {bsdf: red, style: cel, then: disable}
  - {bsdf: green, style: cel, then: disable}
lines:
  n_aux: 16
  reference_width: 256
  types:
    - name: outline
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
      appearance: {type: constant, colour: [0.05, 0.05, 0.3]}
exact:
  inner_samples: [16]
render: {spp: 4, width: 128, height: 128}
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
training: {iterations: 400, paths_per_iter: 8192, batch_size: 8192, batches_per_iter: 4, checkpoint_every: 50}
cached: {gather: 0}
compare:
  reference_spp: 16
  reference_inner_samples: [256]
  exact_spp: [1, 4, 16]
  exact_inner_samples: [[16]]
  train_iterations: [50, 100, 200]
  cached_spp: 16
