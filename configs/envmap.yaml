# Environment-map lighting (an EXR sky with a sun, configs/maps/sky.exr, a procedural map of this
# repository): a mirror ball, rough gold and a plastic cube on a ground disk. The sun casts the
# shadows, the sky fills them; the mirror ball shows the map itself.
type: scene
integrator: {type: path, max_depth: 8}
sensor:
  type: perspective
  fov: 38
  to_world: {lookat: {origin: [0, 1.2, 4.5], target: [0, 0.1, 0], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 64}
  film: {type: hdrfilm, width: 256, height: 160}
sky:
  type: envmap
  filename: maps/sky.exr
  scale: 1.0
  to_world: {rotate: {axis: [0, 1, 0], angle: 100}}
ground:
  type: disk
  to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 4}]
  bsdf: {type: diffuse, reflectance: 0.5}
gold-ball:
  type: sphere
  center: [-1.1, 0, 0]
  radius: 0.5
  bsdf: {type: roughconductor, material: Au, alpha: 0.15, distribution: ggx}
mirror-ball:
  type: sphere
  center: [0, 0, 0]
  radius: 0.5
  bsdf: {type: conductor, material: Ag}
plastic-cube:
  type: cube
  to_world: [{translate: [1.1, -0.1, 0]}, {rotate: {axis: [0, 1, 0], angle: 30}}, {scale: 0.4}]
  bsdf: {type: plastic, diffuse_reflectance: [0.2, 0.5, 0.2]}
