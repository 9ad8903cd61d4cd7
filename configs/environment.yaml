# Environment lighting: spheres and a conductor cube under a constant sky (no other light).
type: scene
integrator: {type: path, max_depth: 8, hide_emitters: false}
sensor:
  type: perspective
  fov: 38
  to_world: {lookat: {origin: [0, 1.2, 4.5], target: [0, 0.1, 0], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 64}
  film: {type: hdrfilm, width: 256, height: 160}
sky:
  type: constant
  radiance: {type: rgb, value: [0.9, 0.95, 1.0]}
ground:
  type: disk
  to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 4}]
  bsdf: {type: diffuse, reflectance: 0.5}
white-ball:
  type: sphere
  center: [-1.1, 0, 0]
  radius: 0.5
  bsdf: {type: diffuse, reflectance: 0.8}
mirror-ball:
  type: sphere
  center: [0, 0, 0]
  radius: 0.5
  bsdf: {type: conductor, material: Ag}
plastic-cube:
  type: cube
  to_world: [{translate: [1.1, -0.1, 0]}, {rotate: {axis: [0, 1, 0], angle: 30}}, {scale: 0.4}]
  bsdf: {type: plastic, diffuse_reflectance: [0.2, 0.5, 0.2]}
