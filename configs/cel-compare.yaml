# Exact vs cached on the cel-shaded Cornell box, cel at the first hit (later vertices
# unstyled), so a near-unbiased exact reference (N = 4096, 16 spp) is affordable. With cel at every
# depth (configs/cel-cornell.yaml) the exact reference's cost grows exponentially with depth.
description: Cel-shaded Cornell box for the exact-vs-cached benchmark (128x128).
scene: cornell-box
styles:
  cel: {type: cel, thresholds: [0.15, 0.5], levels: [0.05, 0.3, 0.8]}
bindings:
  - {bsdf: white, style: cel, then: disable}
  - {bsdf: red, style: cel, then: disable}
  - {bsdf: green, style: cel, then: disable}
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
      # beta2 0.9999 (tcnn's NRC: 0.99): off-emitter relMSE, mean of two seeds after 100 / 200 / 400
      # iterations, cel-compare 0.0030 / 0.0034 / 0.0022 -> 0.0029 / 0.0024 / 0.0019, toon-metal
      # 0.0027 / 0.0020 / 0.0018 -> 0.0023 / 0.0019 / 0.0019 (benchmarks/cache_variants.py --seeds 0,1).
      nested: {otype: Adam, learning_rate: 0.01, beta1: 0.9, beta2: 0.9999, epsilon: 1.0e-8}
training: {iterations: 800, paths_per_iter: 8192, batch_size: 8192, batches_per_iter: 4, checkpoint_every: 50}
cached: {gather: 0}
compare:
  # N = 4096: the reference's own blur of cel's steps (the noise of its inner estimate) must stay
  # well below the errors compared; a reference with N = 1024 blurs them half as much as N = 64
  # does (see the README). About 15 minutes: render it once with `compare --reference-only`.
  reference_spp: 16
  reference_inner_samples: [4096]
  # The reference's pixel noise (a light's outline above all) taken out by a control variate:
  # a control cache of its own seeds, rendered at its camera samples and at 1024 spp (2-3 min).
  reference_control: true
  exact_spp: [1, 4, 16, 64, 256]
  # Exact curves at N = 16 (the run's setting) and N = 64; cached is judged against the best.
  exact_inner_samples: [[16], [64]]
  train_iterations: [50, 100, 200, 400]
  cached_spp: 64
