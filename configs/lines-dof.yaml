# Feature lines under depth of field (LLaT S1.4): every auxiliary camera ray shares its base
# ray's lens sample, so lines are sharp on the focused sphere and blur with the defocus on the
# near and far ones, as the surfaces do.
description: Outlines on three spheres with a thin-lens camera focused on the middle one.
scene: dof.yaml
lines:
  n_aux: 16
  reference_width: 320
  types:
    - name: outline
      metric: shape
      stencil: {type: disk, radius: 3.0}
      comparisons: 16
      appearance: {type: constant, colour: [0.0, 0.0, 0.0]}
render: {spp: 64, width: 320, height: 200}
