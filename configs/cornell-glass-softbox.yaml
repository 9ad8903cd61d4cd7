# cornell-glass.yaml under a large ceiling light (a softbox over 1.2 x 0.8 of the 2 x 2 ceiling, of
# the small light's power): the glass sphere's caustic on the floor is a soft glow rather than a
# sharp spot that only rare paths find (for the exact-vs-cached config cel-glass-softbox-compare.yaml).
type: scene
integrator: {type: path, max_depth: 8}
sensor:
  type: perspective
  fov_axis: smaller
  near_clip: 0.001
  far_clip: 100.0
  focus_distance: 1000
  fov: 39.3077
  to_world: {lookat: {origin: [0, 0, 3.9], target: [0, 0, 0], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 64}
  film:
    type: hdrfilm
    width: 96
    height: 96
    rfilter: {type: box}
    pixel_format: rgb
    component_format: float32
white: {type: diffuse, reflectance: {type: rgb, value: [0.885809, 0.698859, 0.666422]}}
green: {type: diffuse, reflectance: {type: rgb, value: [0.105421, 0.37798, 0.076425]}}
red: {type: diffuse, reflectance: {type: rgb, value: [0.570068, 0.0430135, 0.0443706]}}
light:
  type: rectangle
  to_world:
    - translate: [0.0, 0.99, 0.01]
    - rotate: {axis: [1, 0, 0], angle: 90}
    - scale: [0.6, 0.4, 0.4]
  bsdf: {type: ref, id: white}
  emitter: {type: area, radiance: {type: rgb, value: [3.348, 2.5469, 1.2297]}}
floor:
  type: rectangle
  to_world: [{translate: [0.0, -1.0, 0.0]}, {rotate: {axis: [1, 0, 0], angle: -90}}]
  bsdf: {type: ref, id: white}
ceiling:
  type: rectangle
  to_world: [{translate: [0.0, 1.0, 0.0]}, {rotate: {axis: [1, 0, 0], angle: 90}}]
  bsdf: {type: ref, id: white}
back:
  type: rectangle
  to_world: {translate: [0.0, 0.0, -1.0]}
  bsdf: {type: ref, id: white}
green-wall:
  type: rectangle
  to_world: [{translate: [1.0, 0.0, 0.0]}, {rotate: {axis: [0, 1, 0], angle: -90}}]
  bsdf: {type: ref, id: green}
red-wall:
  type: rectangle
  to_world: [{translate: [-1.0, 0.0, 0.0]}, {rotate: {axis: [0, 1, 0], angle: 90}}]
  bsdf: {type: ref, id: red}
glass-sphere:
  type: sphere
  center: [0.35, -0.62, 0.35]
  radius: 0.38
  bsdf: {type: dielectric, int_ior: 1.5}
large-box:
  type: cube
  to_world: [{translate: [-0.33, -0.4, -0.28]}, {rotate: {axis: [0, 1, 0], angle: 18.25}}, {scale: [0.3, 0.61, 0.3]}]
  bsdf: {type: ref, id: white}
