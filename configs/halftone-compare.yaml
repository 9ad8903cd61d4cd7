# Exact vs cached off the cache's home scene (issue 14): object-space halftone dots on the walls
# and boxes of the Cornell box (diffuse only), first hit, 96x96. The dot radius follows I, so an
# error in I moves every dot's rim. The cache settings are cel-compare's.
description: Halftone dots on the Cornell box, exact against cached (96x96).
scene: cornell-box
styles:
  dots: {type: halftone, spacing: 0.08, radius: 1.3, radius_scale: 0.7, dark_tone: 0.05, light_tone: 1.0}
bindings:
  - {bsdf: white, style: dots, then: disable}
  - {bsdf: red, style: dots, then: disable}
  - {bsdf: green, style: dots, then: disable}
exact:
  inner_samples: [16]
render: {spp: 4, width: 96, height: 96}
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
      # beta2 0.9999 as in cel-compare (measured there and on toon-metal-compare, not on this scene).
      nested: {otype: Adam, learning_rate: 0.01, beta1: 0.9, beta2: 0.9999, epsilon: 1.0e-8}
training: {iterations: 400, paths_per_iter: 8192, batch_size: 8192, batches_per_iter: 4, checkpoint_every: 50}
cached: {gather: 0}
compare:
  reference_spp: 16
  reference_inner_samples: [4096]
  # The reference's pixel noise (a light's outline above all) taken out by a control variate:
  # a control cache of its own seeds, rendered at its camera samples and at 1024 spp (2-3 min).
  reference_control: true
  exact_spp: [1, 4, 16, 64, 256]
  exact_inner_samples: [[16], [64]]
  train_iterations: [50, 100, 200, 400]
  cached_spp: 64
