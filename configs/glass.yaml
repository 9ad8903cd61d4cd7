# Refraction: a smooth glass sphere, a frosted (rough dielectric) icosphere from a PLY file and
# a two-sided diffuse card, under an area light in a closed grey room.
type: scene
integrator: {type: path, max_depth: 12, rr_depth: 6}
sensor:
  type: perspective
  fov: 45
  fov_axis: x
  to_world: {lookat: {origin: [0, 0.2, 3.5], target: [0, -0.3, 0], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 64}
  film: {type: hdrfilm, width: 240, height: 180}
grey: {type: diffuse, reflectance: 0.6}
checker-blue: {type: diffuse, reflectance: [0.1, 0.2, 0.6]}
light:
  type: disk
  to_world: [{translate: [0, 0.98, 0]}, {rotate: {axis: [1, 0, 0], angle: 90}}, {scale: 0.4}]
  emitter: {type: area, radiance: 15}
room:
  type: cube
  to_world: {scale: [1.6, 1.0, 4.5]}
  flip_normals: true
  bsdf: {type: ref, id: grey}
glass-ball:
  type: sphere
  center: [-0.45, -0.6, 0.2]
  radius: 0.4
  bsdf: {type: dielectric, int_ior: bk7, ext_ior: air}
frosted:
  type: ply
  filename: meshes/ico.ply
  to_world: [{translate: [0.5, -0.65, -0.2]}, {scale: 0.35}]
  bsdf: {type: roughdielectric, alpha: 0.2, int_ior: 1.5, distribution: ggx}
card:
  type: rectangle
  to_world: [{translate: [0, -0.3, -0.9]}, {rotate: {axis: [0, 1, 0], angle: 20}}, {scale: [0.5, 0.5, 1]}]
  bsdf: {type: twosided, bsdf: {type: ref, id: checker-blue}}
