# Cel-shaded Cornell box (SRE supplemental S5.2 cel form), exact SRE path tree.
description: Cornell box with SRE cel shading on every wall, direct application with 16/4/1 inner samples.
scene: cornell-box
styles:
  cel: {type: cel, thresholds: [0.15, 0.5], levels: [0.05, 0.3, 0.8]}
# The light shares BSDF `white` with the walls; a BSDF binding does not style an emissive shape
# (cel would cut its radiance from ~13 to 0.8 and leave every wall on the lowest level).
bindings:
  - {bsdf: white, style: cel}
  - {bsdf: red, style: cel}
  - {bsdf: green, style: cel}
exact:
  estimator: direct
  inner_samples: [16, 4, 1]
render: {spp: 16, width: 128, height: 128}
# The cached side (NL-NRC) and the exact-vs-cached comparison.
cache:
  network: {otype: FullyFusedMLP, activation: ReLU, output_activation: None, n_neurons: 64, n_hidden_layers: 4}
  loss: {otype: RelativeL2}
training: {iterations: 200, paths_per_iter: 8192, batch_size: 8192, batches_per_iter: 4, checkpoint_every: 50}
cached: {gather: 16}
compare:
  reference_spp: 16
  reference_inner_samples: [64, 4, 1]
  exact_spp: [1, 2, 4, 8, 16]
  train_iterations: [25, 50, 100, 200]
  cached_spp: 4
