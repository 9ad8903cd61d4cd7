# Exact vs cached off the cache's home scene (issue 14): cel on the walls and the large box of a
# Cornell box whose small box is a glass sphere (cel-compare's style). Each path's first diffuse
# vertex is styled (then: disable), so the cel walls are also seen through the glass and in its
# reflection, and the glass's caustic on the floor is a cel band. 96x96; the cache settings are
# cel-compare's.
description: Cel walls seen directly and through glass, exact against cached (96x96).
scene: cornell-glass.yaml
styles:
  cel: {type: cel, thresholds: [0.15, 0.5], levels: [0.05, 0.3, 0.8]}
bindings:
  - {bsdf: white, style: cel, then: disable}
  - {bsdf: red, style: cel, then: disable}
  - {bsdf: green, style: cel, then: disable}
exact:
  inner_samples: [16]
render: {spp: 4}
cache:
  # As cel-glass-softbox-compare: the cache learns what light sampling leaves, the cached render
  # takes 64 lattice light samples where it queries. Off-emitter relMSE, 64 spp, seed 0, 100 /
  # 400 it: without 0.00835 / 0.00583, with 0.00494 / 0.00320 (benchmarks/cache_variants.py);
  # through compare 0.34x the best exact curve from 200 it (0.41x before).
  split_direct: true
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
cached: {gather: 0, direct_samples: 64}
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
