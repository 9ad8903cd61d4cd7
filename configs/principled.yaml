# Mitsuba's principled BSDF under the EXR sky (configs/maps/sky.exr): the back row sweeps
# metallic (0, 0.5, 1) at roughness 0.3, the front row shows a rough dielectric with sheen and
# clearcoat, an anisotropic brushed metal and a glossy tinted dielectric; the floor's base colour
# is a tile texture.
type: scene
integrator: {type: path, max_depth: 8}
sensor:
  type: perspective
  fov: 40
  to_world: {lookat: {origin: [0, 2.2, 5.2], target: [0, 0.1, 0.2], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 64}
  film: {type: hdrfilm, width: 320, height: 200}
sky:
  type: envmap
  filename: maps/sky.exr
  to_world: {rotate: {axis: [0, 1, 0], angle: 100}}
floor:
  type: rectangle
  to_world: [{translate: [0, -0.5, 0]}, {rotate: {axis: [1, 0, 0], angle: -90}}, {scale: 4}]
  bsdf:
    type: principled
    base_color: {type: bitmap, filename: textures/tiles.png, to_uv: {scale: 4}}
    roughness: 0.6
metal-0:
  type: sphere
  center: [-1.2, 0, -0.6]
  radius: 0.5
  bsdf: {type: principled, base_color: [0.9, 0.6, 0.25], metallic: 0.0, roughness: 0.3}
metal-half:
  type: sphere
  center: [0, 0, -0.6]
  radius: 0.5
  bsdf: {type: principled, base_color: [0.9, 0.6, 0.25], metallic: 0.5, roughness: 0.3}
metal-1:
  type: sphere
  center: [1.2, 0, -0.6]
  radius: 0.5
  bsdf: {type: principled, base_color: [0.9, 0.6, 0.25], metallic: 1.0, roughness: 0.3}
velvet:
  type: sphere
  center: [-1.2, -0.1, 0.8]
  radius: 0.4
  bsdf: {type: principled, base_color: [0.15, 0.2, 0.6], roughness: 0.8, sheen: 1.0, sheen_tint: 0.5,
         clearcoat: 1.0, clearcoat_gloss: 0.8}
brushed:
  type: sphere
  center: [0, -0.1, 0.8]
  radius: 0.4
  bsdf: {type: principled, base_color: [0.8, 0.8, 0.85], metallic: 1.0, roughness: 0.45, anisotropic: 0.9}
lacquer:
  type: sphere
  center: [1.2, -0.1, 0.8]
  radius: 0.4
  bsdf: {type: principled, base_color: [0.7, 0.1, 0.1], roughness: 0.1, specular: 0.8, spec_tint: 0.3}
