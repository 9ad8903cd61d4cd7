"""Mitsuba 3 XML scenes: the reader gives the scene Mitsuba itself loads from the same file (the
same camera, world-space geometry and material parameters), ``-D`` and ``<default>`` work as
in Mitsuba, and bad files fail in one line naming the file and the line."""

from __future__ import annotations

import os

import numpy as np
import pytest

from nlnrc_style.errors import ConfigError
from nlnrc_style.scene.loader import load_scene_file
from nlnrc_style.scene.mitsuba_xml import read_xml_scene
from training.cli import main

HERE = os.path.join(os.path.dirname(__file__), "data", "xml")
ROOM = os.path.join(os.path.dirname(__file__), "..", "configs", "xml", "room.xml")
GLASS = os.path.join(HERE, "glass.xml")


@pytest.fixture(scope="module")
def mi():
    m = pytest.importorskip("mitsuba")
    m.set_variant("scalar_rgb")
    return m


def _matrix(t) -> np.ndarray:
    return np.array(t.matrix, dtype=np.float64)


def _shape_vertices(sc, i) -> np.ndarray:
    s = sc.shapes[i]
    return sc.tri_p[s.tri_start:s.tri_start + s.tri_count].reshape(-1, 3)


def _pairs(sc, ms):
    """Our shapes with Mitsuba's (Mitsuba does not keep the file order): by id, then the
    shapes without one in file order."""
    theirs = list(ms.shapes())
    by_id = {s.id(): s for s in theirs if s.id()}
    unnamed = iter(s for s in theirs if not s.id())
    assert len(theirs) == len(sc.shapes)
    return [(i, ours, by_id[ours.name] if ours.name in by_id else next(unnamed)) for i, ours in enumerate(sc.shapes)]


def _check_geometry(sc, ms, mi):
    """Every shape: spheres by centre and radius, rectangles and disks by their vertices mapped
    back through Mitsuba's to_world, meshes by their vertex sets."""
    params = mi.traverse(ms)
    for i, ours, theirs in _pairs(sc, ms):
        key = theirs.id()
        if ours.plugin == "sphere":
            bb = theirs.bbox()
            want_c = (np.array(bb.min) + np.array(bb.max)) / 2
            np.testing.assert_allclose(sc.shape_center[i], want_c, atol=1e-5)
            np.testing.assert_allclose(sc.shape_radius[i], (bb.max[0] - bb.min[0]) / 2, rtol=1e-5)
        elif ours.plugin in ("rectangle", "disk"):
            m = _matrix(params[f"{key}.to_world"])
            v = _shape_vertices(sc, i)
            local = (np.linalg.inv(m) @ np.c_[v, np.ones(len(v))].T).T[:, :3]
            np.testing.assert_allclose(local[:, 2], 0.0, atol=1e-5)
            if ours.plugin == "rectangle":
                np.testing.assert_allclose(np.abs(local[:, :2]), 1.0, atol=1e-5)
            else:
                r = np.linalg.norm(local[:, :2], axis=1)
                assert r.max() == pytest.approx(1.0, abs=1e-5) and np.all(r <= 1 + 1e-5)
        else:
            theirs_v = np.array(params[f"{key}.vertex_positions"], dtype=np.float64).reshape(-1, 3)
            ours_v = np.unique(np.round(_shape_vertices(sc, i), 4), axis=0)
            np.testing.assert_allclose(ours_v, np.unique(np.round(theirs_v, 4), axis=0), atol=2e-4)


def _check_camera(sc, ms):
    sensor = ms.sensors()[0]
    np.testing.assert_allclose(sc.camera.to_world, _matrix(sensor.world_transform()), atol=1e-5)
    assert (sc.width, sc.height) == tuple(sensor.film().size())
    for u, v in ((0.0, 0.0), (1.0, 1.0), (0.3, 0.7)):
        ray, _ = sensor.sample_ray(0.0, 0.5, [u, v], [0.5, 0.5])
        o, d, _ = sc.camera.generate_rays(np.array([u]), np.array([v]), None)
        np.testing.assert_allclose(d[0], np.array(ray.d), atol=1e-5)
        np.testing.assert_allclose(o[0], np.array(ray.o), atol=1e-5)


def test_room_matches_mitsubas_load_of_the_same_file(mi):
    sc = load_scene_file(ROOM)
    ms = mi.load_file(ROOM)
    _check_camera(sc, ms)
    _check_geometry(sc, ms, mi)
    assert sc.spp == ms.sensors()[0].sampler().sample_count() == 4
    p = mi.traverse(ms)
    d = read_xml_scene(ROOM)
    # parameters as Mitsuba parsed them: the $wall default, an <rgb> with spaces, a nested twosided
    np.testing.assert_allclose(d["white"]["reflectance"], p["white.reflectance.value"], rtol=1e-6)
    np.testing.assert_allclose(d["back"]["bsdf_1"]["bsdf_1"]["reflectance"], p["back.bsdf.brdf_0.reflectance.value"],
                               rtol=1e-6)
    np.testing.assert_allclose(d["box"]["bsdf_1"]["diffuse_reflectance"], p["box.bsdf.diffuse_reflectance.value"],
                               rtol=1e-6)
    assert d["metal"]["alpha"] == pytest.approx(p["metal.alpha.value"], rel=1e-6)
    np.testing.assert_allclose(d["lamp"]["emitter_1"]["radiance"], p["lamp.emitter.radiance.value"], rtol=1e-6)
    # and as the renderer resolved them (the diffuse albedo), names from ids and implicit keys
    white = sc.materials.names.index("white")
    kind = sc.materials.kinds[sc.materials.mat_kind[white]]
    np.testing.assert_allclose(kind.albedo_table[sc.materials.mat_row[white]], 0.6)
    assert [s.name for s in sc.shapes] == ["floor", "back", "ball", "box", "lamp"]
    assert sc.materials.twosided[sc.materials.names.index("back.bsdf_1")]
    assert sc.emitters[sc.shapes[4].emitter].radiance.tolist() == [12.0, 11.0, 9.0]


def test_thinlens_glass_and_lights_match_mitsuba(mi):
    sc = load_scene_file(GLASS)
    ms = mi.load_file(GLASS)
    assert sc.camera.aperture_radius == pytest.approx(0.05)
    assert sc.camera.focus_distance == pytest.approx(4.0)
    sensor = ms.sensors()[0]
    np.testing.assert_allclose(sc.camera.to_world, _matrix(sensor.world_transform()), atol=1e-5)
    _check_geometry(sc, ms, mi)
    assert sc.env is not None and np.allclose(sc.env.radiance, [0.3, 0.35, 0.4])
    assert [type(e).__name__ for e in sc.emitters].count("PointEmitter") == 1


def test_defines_win_over_defaults_as_in_mitsuba(mi):
    sc = load_scene_file(ROOM, defines={"res": "20", "wall": "0.25"})
    ms = mi.load_file(ROOM, res=20, wall=0.25)
    assert (sc.width, sc.height) == tuple(ms.sensors()[0].film().size()) == (20, 20)
    d = read_xml_scene(ROOM, {"wall": "0.25"})
    np.testing.assert_allclose(d["white"]["reflectance"], mi.traverse(ms)["white.reflectance.value"], rtol=1e-6)


def test_the_command_line_renders_an_xml_scene_with_D(tmp_path, capsys):
    out = tmp_path / "room.exr"
    assert main(["render", ROOM, "--spp", "2", "-D", "res=12", "--out", str(out), "--no-progress"]) == 0
    import OpenEXR

    with OpenEXR.File(str(out)) as f:
        rgb = f.parts[0].channels["RGB"].pixels
    assert rgb.shape[:2] == (12, 12) and np.isfinite(rgb).all() and rgb.mean() > 0.01


def _write(tmp_path, body: str, name: str = "s.xml") -> str:
    p = tmp_path / name
    p.write_text('<?xml version="1.0"?>\n<scene version="3.0.0">\n' + body + "\n</scene>\n")
    return str(p)


CAM = '<sensor type="perspective"><film type="hdrfilm"><integer name="width" value="8"/></film></sensor>'


@pytest.mark.parametrize("body,match", [
    ('<shape type="teapot"/>', r"line 4: unsupported shape plugin 'teapot' \(allowed: rectangle, cube, disk, sphere"),
    ('<shape type="diffuse"/>', r"line 4: unsupported shape plugin 'diffuse'"),
    ('<shape type="sphere">\n<bsdf type="diffuse">\n<texture type="bitmap" name="reflectance"/>\n</bsdf>\n</shape>',
     r"line 6: .*reflectance: a bitmap needs a 'filename'"),
    ('<shape type="sphere">\n<bsdf type="diffuse">\n<texture type="noise" name="reflectance"/>\n</bsdf>\n</shape>',
     r"line 6: unsupported texture plugin 'noise' \(allowed: bitmap, checkerboard\)"),
    ('<shape type="sphere">\n<float name="radius" value="-1"/>\n</shape>', r"line 5: shape_1.radius: must be > 0"),
    ('<shape type="sphere">\n<float name="radius" value="$r"/>\n</shape>', r"line 5: \$r is not defined"),
    ('<shape type="sphere" id="a"/>\n<shape type="sphere" id="a"/>', r"line 5: id 'a' is used twice"),
    ('<shape type="sphere">\n<float name="radius" value="big"/>\n</shape>', r"line 5: value: expected numbers"),
    ('<include filename="missing.xml"/>', r"line 4: <include> file not found"),
    ('<shape type="sphere">\n<rgb value="1"/>\n</shape>', r"line 5: <rgb> needs the attribute 'name'"),
    ('<shape type="sphere">\n<bsdf type="diffuse">\n<spectrum name="reflectance" value="700:0.1, 400:0.9"/>\n'
     '</bsdf>\n</shape>', r"line 6: <spectrum> needs at least two pairs with increasing wavelengths"),
    ('<shape type="sphere">\n<transform name="to_world"><shear value="1"/></transform>\n</shape>',
     r"line 5: unknown transform step <shear>"),
    ('<shape type="sphere">\n<bsdf type="diffuse">\n<float name="roughness" value="1"/>\n</bsdf>\n</shape>',
     r"line 6: .*roughness"),
    ('<shape type="sphere"', r"cannot parse XML"),
    ('<float name="x" value="1"/>', r"line 4: <float> directly in <scene>"),
])
def test_bad_files_fail_in_one_line_with_the_line_number(tmp_path, body, match):
    path = _write(tmp_path, CAM + "\n" + body)
    with pytest.raises(ConfigError, match=match) as e:
        load_scene_file(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(path)


def test_principled_with_transmission_loads_as_principled(tmp_path):
    body = ('<shape type="sphere">\n<bsdf type="principled">\n<rgb name="base_color" value="0.8, 0.2, 0.1"/>\n'
            '<float name="spec_trans" value="0.7"/>\n<float name="metallic" value="0.4"/>\n</bsdf>\n</shape>\n'
            '<emitter type="constant"/>')
    sc = load_scene_file(_write(tmp_path, CAM + "\n" + body))
    kind = sc.materials.kinds[sc.materials.mat_kind[0]]
    assert kind.name == "principled" and not sc.warnings
    assert np.isclose(kind.packed[0, 4], 0.4) and np.isclose(kind.packed[0, 16], 0.7)


def test_a_blend_is_built_and_one_it_cannot_build_stands_in_permissively(tmp_path):
    """A mask inside a blend fails at its line (a stand-in with --permissive); a textured nested
    BSDF is built."""
    blend = ('<shape type="sphere">\n<bsdf type="blendbsdf">\n<float name="weight" value="0.3"/>\n'
             '<bsdf type="diffuse"/>\n<bsdf type="mask">\n'
             '<float name="opacity" value="0.5"/>\n<bsdf type="diffuse"/>\n</bsdf>\n</bsdf>\n</shape>\n'
             '<emitter type="constant"/>')
    path = _write(tmp_path, CAM + "\n" + blend)
    with pytest.raises(ConfigError, match=r"line 8: shape_1.bsdf_1.bsdf_2: a mask inside a blendbsdf"):
        load_scene_file(path)
    sc = load_scene_file(path, permissive=True)
    assert any("line 5: shape_1.bsdf_1: blendbsdf replaced by its first nested BSDF" in w for w in sc.warnings)
    plain = _write(tmp_path, CAM + "\n" + blend.replace('<bsdf type="mask">\n<float name="opacity" value="0.5"/>\n'
                                                        '<bsdf type="diffuse"/>\n</bsdf>', '<bsdf type="diffuse">\n'
                                                        '<texture type="checkerboard" name="reflectance"/>\n</bsdf>'),
                   "plain.xml")
    sc = load_scene_file(plain)
    kind = sc.materials.kinds[sc.materials.mat_kind[sc.materials.names.index("shape_1.bsdf_1")]]
    assert kind.name == "blendbsdf" and not sc.warnings


def test_normal_and_bump_maps_load_from_xml(mi, tmp_path):
    """Mitsuba's XML spelling of both maps (the normal map a named texture, the bump map's heights
    an unnamed nested one) loads as the perturbed materials, and Mitsuba loads the same file."""
    from PIL import Image

    from nlnrc_style.kernels import bsdf_kernels as K

    Image.fromarray(np.full((4, 4, 3), [128, 150, 255], np.uint8)).save(tmp_path / "n.png")
    Image.fromarray((np.arange(16).reshape(4, 4) * 16).astype(np.uint8)).save(tmp_path / "h.png")
    body = ('<shape type="sphere" id="a">\n<bsdf type="normalmap">\n<texture type="bitmap" name="normalmap">\n'
            '<string name="filename" value="n.png"/>\n<boolean name="raw" value="true"/>\n</texture>\n'
            '<boolean name="use_shadowing_function" value="false"/>\n<bsdf type="diffuse"/>\n</bsdf>\n</shape>\n'
            '<shape type="sphere" id="b">\n<bsdf type="twosided">\n<bsdf type="bumpmap">\n'
            '<float name="scale" value="0.5"/>\n<texture type="bitmap">\n<string name="filename" value="h.png"/>\n'
            '</texture>\n<bsdf type="roughplastic"/>\n</bsdf>\n</bsdf>\n</shape>\n<emitter type="constant"/>')
    path = _write(tmp_path, CAM + "\n" + body)
    sc = load_scene_file(path)
    assert not sc.warnings
    a, b = sc.materials.names.index("a.bsdf_1"), sc.materials.names.index("b.bsdf_1")
    assert sc.mat_code[a] == K.PERTURBED + K.DIFFUSE and int(sc.mat_prm[a, K.PFLAG_SLOT]) == K.PFLAG_FLIP
    assert sc.mat_code[b] == K.PERTURBED + K.ROUGHPLASTIC and sc.materials.twosided[b]
    assert int(sc.mat_prm[b, K.PFLAG_SLOT]) == K.PFLAG_FLIP | K.PFLAG_SHADOW | K.PFLAG_BUMP
    assert sc.mats.tex.bind[sc.mats.tex.mat_tex[b, 0], 4] == 0.5  # the scale
    mi.load_file(path)  # Mitsuba reads the same file


def test_an_include_cycle_stops_with_a_message(tmp_path):
    _write(tmp_path, '<include filename="b.xml"/>', "a.xml")
    _write(tmp_path, '<include filename="a.xml"/>', "b.xml")
    with pytest.raises(ConfigError, match="includes nested deeper than"):
        load_scene_file(str(tmp_path / "a.xml"))


def test_errors_in_an_included_file_name_that_file(tmp_path):
    _write(tmp_path, '<shape type="sphere">\n<float name="radius" value="-1"/>\n</shape>', "part.xml")
    main_xml = _write(tmp_path, CAM + '\n<include filename="part.xml"/>', "main.xml")
    with pytest.raises(ConfigError) as e:
        load_scene_file(main_xml)
    assert str(e.value).startswith(str(tmp_path / "part.xml") + ": line 4: shape_1.radius:")


def test_a_run_config_over_an_xml_scene_takes_D_and_scene_set(tmp_path):
    import OpenEXR

    def mean(*extra):
        out = tmp_path / f"r{len(extra)}.exr"
        assert main(["render", "configs/xml-room-halftone.yaml", "--spp", "2", "--width", "16", "--height", "16",
                     "--out", str(out), "--no-progress", *extra]) == 0
        with OpenEXR.File(str(out)) as f:
            return float(np.mean(f.parts[0].channels["RGB"].pixels))

    base = mean()
    assert mean("-D", "wall=0.05") < 0.9 * base  # the $wall parameter of the XML (the floor)
    assert mean("--set", "scene.lamp.emitter_1.radiance=1") < 0.3 * base  # a key of the XML's dict


ARTIST = """<?xml version="1.0"?>
<scene version="3.0.0">
    <integrator type="volpath"><integer name="max_depth" value="4"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, 1, 4" target="0, 0.5, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="16"/><integer name="height" value="12"/></film>
    </sensor>
    <emitter type="envmap"><string name="filename" value="sky.exr"/><float name="scale" value="2"/></emitter>
    <emitter type="spot">
        <transform name="to_world"><lookat origin="0, 3, 0" target="0, 0, 0" up="0, 0, 1"/></transform>
        <rgb name="intensity" value="10"/><float name="cutoff_angle" value="30"/>
    </emitter>
    <emitter type="directional"><vector name="direction" value="0, -1, 0"/></emitter>
    <shape type="sphere" id="ball">
        <bsdf type="principledthin">
            <texture type="bitmap" name="base_color"><string name="filename" value="paint.png"/></texture>
            <float name="roughness" value="0.4"/><float name="metallic" value="0.3"/>
        </bsdf>
    </shape>
    <shape type="rectangle" id="floor">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="3"/></transform>
        <bsdf type="mask">
            <float name="opacity" value="0.5"/>
            <bsdf type="diffuse">
                <texture type="checkerboard" name="reflectance">
                    <rgb name="color0" value="0.8"/><rgb name="color1" value="0.2"/>
                </texture>
                <float name="sheen" value="1"/>
            </bsdf>
        </bsdf>
    </shape>
    <shape type="sphere" id="cup"><bsdf type="pplastic"/></shape>
    <shape type="disk" id="pane"><bsdf type="thindielectric"><float name="int_ior" value="1.5"/>
        <spectrum name="specular_transmittance" value="400:0.2, 500:0.4, 600:0.6"/></bsdf></shape>
</scene>
"""


def test_permissive_reading_replaces_what_it_cannot_load_and_says_so(tmp_path):
    import OpenEXR
    from PIL import Image

    Image.fromarray(np.full((4, 4, 3), [255, 128, 0], np.uint8)).save(tmp_path / "paint.png")
    sky = np.ascontiguousarray(np.broadcast_to(np.array([0.25, 0.5, 1.0], np.float32), (4, 8, 3)))
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, {"RGB": sky}) as f:
        f.write(str(tmp_path / "sky.exr"))
    path = tmp_path / "artist.xml"
    path.write_text(ARTIST)
    with pytest.raises(ConfigError, match=r"line 3: unsupported integrator plugin 'volpath' \(allowed: path\)"):
        load_scene_file(str(path))
    sc = load_scene_file(str(path), permissive=True)
    w = "\n".join(sc.warnings)
    for what in ("integrator 'volpath' replaced by 'path'",
                 "bsdf 'pplastic' replaced by 'plastic'",
                 "ball.bsdf_1.metallic: dropped",
                 "floor.bsdf_1.bsdf_1.sheen: dropped"):
        assert what in w, what
    assert all(": line " in x for x in sc.warnings if "dropped" in x or "replaced" in x)
    # the stand-ins' values: sky mean x scale, the texture's sRGB-decoded mean, the point light's place
    assert type(sc.env).__name__ == "EnvmapEmitter"  # supported: kept (a uniform map: its mean x scale)
    np.testing.assert_allclose(sc.env.radiance, [0.5, 1.0, 2.0], rtol=1e-6)
    ball = sc.materials.names.index("ball.bsdf_1")
    kind = sc.materials.kinds[sc.materials.mat_kind[ball]]
    assert kind.name == "principledthin"  # supported: kept, its unknown 'metallic' dropped
    np.testing.assert_allclose(kind.albedo_table[sc.materials.mat_row[ball]][[0, 2]], [1.0, 0.0], atol=1e-6)
    # its base colour's bitmap is kept as its texture (no mean-colour warning)
    assert "replaced by its mean" not in w and sc.materials.bindings[ball][0].albedo
    spot = next(e for e in sc.emitters if type(e).__name__ == "SpotEmitter")  # supported: kept
    np.testing.assert_allclose(spot.position, [0, 3, 0], atol=1e-9)
    np.testing.assert_allclose(spot.axis, [0, -1, 0], atol=1e-9)
    assert spot.cutoff == pytest.approx(np.radians(30)) and spot.beam_width == pytest.approx(np.radians(22.5))
    assert sc.integrator.max_depth == 4
    sun = next(e for e in sc.emitters if type(e).__name__ == "DirectionalEmitter")  # supported: kept
    np.testing.assert_allclose(sun.direction, [0, -1, 0])
    floor = sc.materials.names.index("floor.bsdf_1")
    assert sc.materials.opacity[floor] == 0.5  # mask: supported, kept
    assert "checkerboard" not in w and len(sc.materials.bindings[floor]) == 1  # a texture: supported, kept
    pane = sc.materials.names.index("pane.bsdf_1")
    assert sc.materials.kinds[sc.materials.mat_kind[pane]].name == "thindielectric"  # supported: kept


SPECTRA = """<scene version="3.0.0">
    <sensor type="perspective"><film type="hdrfilm"><integer name="width" value="8"/>
        <integer name="height" value="8"/></film></sensor>
    <shape type="sphere" id="ball"><bsdf type="diffuse">
        <spectrum name="reflectance" value="400:0.1, 450:0.3, 500:0.8, 600:0.3, 700:0.5"/></bsdf></shape>
    <shape type="sphere" id="sat"><bsdf type="diffuse">
        <spectrum name="reflectance" value="500:0.0, 540:0.0, 545:1.0, 555:1.0, 560:0.0, 600:0.0"/></bsdf></shape>
    <shape type="sphere" id="gold"><bsdf type="conductor">
        <spectrum name="eta" value="400:1.1, 500:0.9, 600:0.3, 700:0.2"/>
        <spectrum name="k" value="400:1.9, 500:1.8, 600:2.9, 700:3.9"/></bsdf></shape>
    <shape type="rectangle" id="lamp"><emitter type="area">
        <spectrum name="radiance" value="380:2.0, 550:9.0, 780:4.0"/></emitter></shape>
</scene>
"""


def test_spectra_of_wavelength_value_pairs_match_mitsubas_rgb(mi, tmp_path):
    """<spectrum> pairs become the RGB Mitsuba's scalar_rgb variant loads them as: D65-weighted
    and clamped to [0, 1] for a reflectance (a saturated green goes out of gamut), unclamped for
    a conductor's eta and k, without the D65 weight inside an emitter."""
    path = tmp_path / "spectra.xml"
    path.write_text(SPECTRA)
    sc = load_scene_file(str(path))
    p = mi.traverse(mi.load_file(str(path)))

    def mat(name):
        return sc.materials.names.index(name)

    for name, key in (("ball.bsdf_1", "ball.bsdf.reflectance.value"), ("sat.bsdf_1", "sat.bsdf.reflectance.value")):
        kind = sc.materials.kinds[sc.materials.mat_kind[mat(name)]]
        np.testing.assert_allclose(kind.albedo_table[sc.materials.mat_row[mat(name)]], p[key], rtol=1e-4, atol=1e-6)
    assert np.array(p["sat.bsdf.reflectance.value"]).min() == 0.0  # clamped, as ours
    prm = np.asarray(sc.mat_prm[mat("gold.bsdf_1")])
    np.testing.assert_allclose(prm[0:3], p["gold.bsdf.eta.value"], rtol=1e-4)
    np.testing.assert_allclose(prm[3:6], p["gold.bsdf.k.value"], rtol=1e-4)
    assert np.array(p["gold.bsdf.k.value"]).max() > 1.0
    lamp = sc.emitters[sc.shapes[[s.name for s in sc.shapes].index("lamp")].emitter]
    np.testing.assert_allclose(lamp.radiance, p["lamp.emitter.radiance.value"], rtol=1e-4)


def test_spectra_convert_like_mitsubas_own_function(mi):
    """scene.spectra.spectrum_to_rgb against mi.spectrum_list_to_srgb on random spectra (with
    and without D65, bounded or not, ranges inside and beyond 360-830 nm)."""
    from nlnrc_style.scene.spectra import spectrum_to_rgb

    g = np.random.default_rng(3)
    for _ in range(40):
        k = int(g.integers(2, 8))
        wl = np.sort(g.choice(np.arange(340.0, 850.0, 3.0), k, replace=False))
        v = g.uniform(0, 2, k)
        for d65 in (True, False):
            for bounded in (True, False):
                want = np.array(mi.spectrum_list_to_srgb(list(wl), list(v), bounded=bounded, d65=d65))
                got, _ = spectrum_to_rgb(wl, v, d65, bounded)
                np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6)


def test_a_spectrum_file_loads_as_mitsuba_reads_it(mi, tmp_path):
    """<spectrum filename="x.spd"> (comments, blank lines) gives a conductor the eta Mitsuba
    loads from the same file; a malformed line fails with the file's line number."""
    (tmp_path / "eta.spd").write_text("# a made-up metal\n400 1.2\n\n500 0.8  # mid\n600 0.35\n700 0.25\n")
    xml = SPECTRA.replace('<spectrum name="eta" value="400:1.1, 500:0.9, 600:0.3, 700:0.2"/>',
                          '<spectrum name="eta" filename="eta.spd"/>')
    path = tmp_path / "spectra.xml"
    path.write_text(xml)
    sc = load_scene_file(str(path))
    p = mi.traverse(mi.load_file(str(path)))
    prm = np.asarray(sc.mat_prm[sc.materials.names.index("gold.bsdf_1")])
    np.testing.assert_allclose(prm[0:3], p["gold.bsdf.eta.value"], rtol=1e-4)
    (tmp_path / "eta.spd").write_text("400 1.2\n500 x\n")
    with pytest.raises(ConfigError, match=r"spectra.xml: line \d+: <spectrum> file 'eta.spd': line 2 is not"):
        load_scene_file(str(path))
