# Glossy transport: a rough gold torus (OBJ with vertex normals), an anisotropic brushed
# aluminium panel, a smooth plastic sphere and a rough plastic sphere (Beckmann, Mitsuba's
# default distribution) in a white room lit by one area light.
type: scene
integrator: {type: path, max_depth: 8}
sensor:
  type: perspective
  fov: 40
  to_world: {lookat: {origin: [0, 0.6, 3.6], target: [0, -0.2, 0], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 64}
  film: {type: hdrfilm, width: 256, height: 192, rfilter: {type: box}}
white: {type: diffuse, reflectance: [0.8, 0.8, 0.8]}
gold: {type: roughconductor, material: Au, alpha: 0.15, distribution: ggx}
brushed: {type: roughconductor, material: Al, alpha_u: 0.05, alpha_v: 0.4, distribution: ggx}
red-plastic: {type: plastic, diffuse_reflectance: [0.6, 0.1, 0.1], int_ior: 1.5}
blue-roughplastic: {type: roughplastic, diffuse_reflectance: [0.1, 0.2, 0.6], alpha: 0.12}
light:
  type: rectangle
  to_world: [{translate: [0, 0.99, 0]}, {rotate: {axis: [1, 0, 0], angle: 90}}, {scale: 0.35}]
  emitter: {type: area, radiance: [12, 11, 10]}
room:
  type: cube
  to_world: {scale: [1.6, 1.0, 4.5]}
  flip_normals: true
  bsdf: {type: ref, id: white}
torus:
  type: obj
  filename: meshes/torus.obj
  to_world: [{translate: [-0.35, -0.6, 0.1]}, {rotate: {axis: [1, 0, 0], angle: 60}}, {scale: 0.55}]
  bsdf: {type: ref, id: gold}
panel:
  type: rectangle
  to_world: [{translate: [0, 0, -0.98]}, {scale: [0.9, 0.6, 1]}]
  bsdf: {type: ref, id: brushed}
ball:
  type: sphere
  center: [0.5, -0.72, 0.3]
  radius: 0.28
  bsdf: {type: ref, id: red-plastic}
rough-ball:
  type: sphere
  center: [0.95, -0.74, -0.35]
  radius: 0.25
  bsdf: {type: ref, id: blue-roughplastic}
