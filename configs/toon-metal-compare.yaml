# Exact vs cached off the cache's home scene (issue 14): the Cornell box with a rough GGX gold
# sphere and a plastic sphere, toon on the walls and the plastic, a colour ramp on the metal,
# styles at the first hit (later vertices unstyled), 96x96. The cache settings are cel-compare's.
description: Toon walls and plastic, a ramp on rough metal, exact against cached (96x96).
scene: cornell-spheres.yaml
styles:
  toon: {type: toon, width: 0.125}
  ramp:
    type: ramp
    scale: 0.5
    smooth: true
    stops:
      - [0.0, [0.12, 0.05, 0.02]]
      - [0.3, [0.75, 0.4, 0.08]]
      - [1.0, [1.0, 0.95, 0.75]]
bindings:
  - {bsdf: white, style: toon, then: disable}
  - {bsdf: red, style: toon, then: disable}
  - {bsdf: green, style: toon, then: disable}
  - {bsdf: plastic, style: toon, then: disable}
  - {bsdf: metal, style: ramp, then: disable}
exact:
  inner_samples: [16]
render: {spp: 4}
cache:
  # The cache learns what light sampling leaves; the cached render takes the direct light by 16
  # lattice light samples. Off-emitter relMSE after 400 it, two seeds, 64 spp: 0.00173 -> 0.00131
  # (benchmarks/cache_variants.py); on cel-compare 0.00134 -> 0.00131, on halftone-compare worse.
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
      # beta2 0.9999 (tcnn's NRC: 0.99): off-emitter relMSE, mean of two seeds after 100 / 200 / 400
      # iterations, cel-compare 0.0030 / 0.0034 / 0.0022 -> 0.0029 / 0.0024 / 0.0019, toon-metal
      # 0.0027 / 0.0020 / 0.0018 -> 0.0023 / 0.0019 / 0.0019 (benchmarks/cache_variants.py --seeds 0,1;
      # toon-metal against an N_d = 1024 reference). Through compare against an N_d = 4096 one,
      # toon-metal's cached / best exact after 400 iterations is 0.74x, no better than with 0.99.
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
