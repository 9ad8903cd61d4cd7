# Exact vs cached off the cache's home scene (issue 14): pen-and-ink hatching on every surface
# of the Cornell box with a rough GGX gold sphere and a plastic sphere (toon-metal-compare's
# scene): three stroke families on cream paper, each drawn where the darkness passes its
# threshold, strokes of fixed width (grow: false), so the image is ink or paper and its tone
# is carried by which layers are on. Styles at the first hit (later vertices unstyled), 96x96;
# the cache settings are toon-metal-compare's.
description: Pen-and-ink hatching over diffuse walls, plastic and rough metal, exact against cached (96x96).
scene: cornell-spheres.yaml
styles:
  ink:
    type: hatching
    scale: 0.22
    grow: false
    ink: [0.03, 0.03, 0.05]
    paper: [0.92, 0.88, 0.78]
    layers:
      - {direction: [1, 1, 0], period: 0.12, threshold: 0.35, width: 0.35}
      - {direction: [1, -1, 0.3], period: 0.12, threshold: 0.6, width: 0.35}
      - {direction: [0, 1, 1], period: 0.1, threshold: 0.85, width: 0.4}
bindings:
  - {bsdf: white, style: ink, then: disable}
  - {bsdf: red, style: ink, then: disable}
  - {bsdf: green, style: ink, then: disable}
  - {bsdf: plastic, style: ink, then: disable}
  - {bsdf: metal, style: ink, then: disable}
exact:
  inner_samples: [16]
render: {spp: 4}
cache:
  # As toon-metal-compare (the split measured there, not on this style).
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
  # The strokes' edges cross pixels whatever the cache's I: their coverage noise falls with the
  # camera samples only, and the cached render's 256 samples cost a few seconds beside training.
  cached_spp: 256
