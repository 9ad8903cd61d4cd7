# cel-glass-compare.yaml under a large ceiling light of the same power (cornell-glass-softbox.yaml):
# the glass sphere's caustic is a soft glow that ordinary paths find. Exact against cached off
# the cache's home scene (issue 14), 96x96; the cache settings are cel-compare's.
description: Cel walls seen directly and through glass under a softbox, exact against cached (96x96).
scene: cornell-glass-softbox.yaml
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
  # The cache learns what light sampling leaves; the cached render takes the large light's direct
  # light by 64 lattice samples where it queries the cache (cached.direct_samples below). Without
  # the split the cached I is 1.4-2.2 % low on every surface; with 16 samples their noise inside
  # cel blurs the bands. Off-emitter relMSE, 64 spp, against two averaged references, 100 / 400 it:
  # no split 0.00352 / 0.00296 (two seeds); split, seed 0: 16 samples 0.0055 / 0.0058, 64
  # 0.00233 / 0.00188 (benchmarks/cache_variants.py). Through compare: 0.21x the best exact
  # curve's error at equal time from 200 it (43 s; see the README). Tuned on this scene.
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
