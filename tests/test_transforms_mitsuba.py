"""``to_world`` against Mitsuba 3's own transforms: step lists compose like Mitsuba's Python
chain (``T().translate(a).rotate(b).scale(c)``: the last step acts on points first), which is
the reverse of the order of the elements of an XML ``<transform>``.

The matrices Mitsuba 3.9 produces are recorded below, so the comparison runs without Mitsuba;
with Mitsuba installed, the recorded values are checked against its Python chain and its XML
loader (``mi.load_string`` of the equivalent ``<transform>``, read back through ``traverse``).
"""

import numpy as np
import pytest

from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.scene.transforms import parse_transform

AFFINE = [[0.5, -0.2, 0.1, 1.5], [0.3, 1.2, 0.0, -0.5], [-0.1, 0.4, 0.9, 2.0], [0.0, 0.0, 0.0, 1.0]]

# Our step lists (YAML form). Mitsuba's chain applies them in this order; its XML in reverse.
CASES = {
    "translate": [{"translate": [1.0, -2.0, 3.0]}],
    "rotate_y90": [{"rotate": {"axis": [0, 1, 0], "angle": 90}}],
    "rotate_oblique": [{"rotate": {"axis": [0.6, 0.0, 0.8], "angle": -37}}],
    "rotate_non_unit_axis": [{"rotate": {"axis": [1, 1, 0], "angle": 30}}],
    "scale_uniform": [{"scale": 2.5}],
    "scale_vector": [{"scale": [2.0, 3.0, 0.5]}],
    "cornell_light": [{"translate": [0.0, 0.99, 0.01]}, {"rotate": {"axis": [1, 0, 0], "angle": 90}},
                      {"scale": [0.23, 0.19, 0.19]}],
    "scale_then_translate": [{"scale": [2.0, 3.0, 4.0]}, {"translate": [1.0, 2.0, 3.0]}],
    "lookat": [{"lookat": {"origin": [1.0, 2.0, 3.0], "target": [0.0, 0.5, 0.0], "up": [0.0, 2.0, 1.0]}}],
    "lookat_then_scale": [{"lookat": {"origin": [0.0, 0.0, 3.9], "target": [0.0, 0.0, 0.0], "up": [0, 1, 0]}},
                          {"scale": [1.0, 2.0, 1.0]}],
    "matrix_then_rotate": [{"matrix": AFFINE}, {"rotate": {"axis": [0, 0, 1], "angle": 45}}],
    "translate_matrix_scale": [{"translate": [0.0, 1.0, 0.0]}, {"matrix": AFFINE}, {"scale": 0.5}],
}

# np.array(<the chain>.matrix) from Mitsuba 3.9 scalar_rgb (float32), rounded to 6 decimals.
# (The last row, [0, 0, 0, 1], is left out.)
MITSUBA = {name: np.array(m + [[0.0, 0.0, 0.0, 1.0]]) for name, m in {
    "translate": [[1.0, 0.0, 0.0, 1.0],
                  [0.0, 1.0, 0.0, -2.0],
                  [0.0, 0.0, 1.0, 3.0]],
    "rotate_y90": [[0.0, 0.0, 1.0, 0.0],
                   [0.0, 1.0, 0.0, 0.0],
                   [-1.0, 0.0, 0.0, 0.0]],
    "rotate_oblique": [[0.871127, 0.481452, 0.096655, 0.0],
                       [-0.481452, 0.798635, 0.361089, 0.0],
                       [0.096655, -0.361089, 0.927509, 0.0]],
    "rotate_non_unit_axis": [[1.0, 0.133975, 0.5, 0.0],
                             [0.133975, 1.0, -0.5, 0.0],
                             [-0.5, 0.5, 0.866025, 0.0]],
    "scale_uniform": [[2.5, 0.0, 0.0, 0.0],
                      [0.0, 2.5, 0.0, 0.0],
                      [0.0, 0.0, 2.5, 0.0]],
    "scale_vector": [[2.0, 0.0, 0.0, 0.0],
                     [0.0, 3.0, 0.0, 0.0],
                     [0.0, 0.0, 0.5, 0.0]],
    "cornell_light": [[0.23, 0.0, 0.0, 0.0],
                      [0.0, 0.0, -0.19, 0.99],
                      [0.0, 0.19, 0.0, 0.01]],
    "scale_then_translate": [[2.0, 0.0, 0.0, 2.0],
                             [0.0, 3.0, 0.0, 6.0],
                             [0.0, 0.0, 4.0, 12.0]],
    "lookat": [[-0.895534, -0.341156, -0.285714, 1.0],
               [-0.199007, 0.881319, -0.428571, 2.0],
               [0.398015, -0.326941, -0.857143, 3.0]],
    "lookat_then_scale": [[-1.0, 0.0, 0.0, 0.0],
                          [0.0, 2.0, 0.0, 0.0],
                          [0.0, 0.0, -1.0, 3.9]],
    "matrix_then_rotate": [[0.212132, -0.494975, 0.1, 1.5],
                           [1.06066, 0.636396, 0.0, -0.5],
                           [0.212132, 0.353553, 0.9, 2.0]],
    "translate_matrix_scale": [[0.25, -0.1, 0.05, 1.5],
                               [0.15, 0.6, 0.0, 0.5],
                               [-0.05, 0.2, 0.45, 2.0]],
}.items()}


def mitsuba_chain(steps):
    import mitsuba as mi

    t = mi.ScalarTransform4f()
    for s in steps:
        (name, v), = s.items()
        if name == "translate":
            t = t.translate(v)
        elif name == "rotate":
            t = t.rotate(v["axis"], v["angle"])
        elif name == "scale":
            t = t.scale(v)
        elif name == "lookat":
            t = t.look_at(origin=v["origin"], target=v["target"], up=v["up"])
        else:
            t = t @ mi.ScalarTransform4f(mi.ScalarMatrix4f(v))
    return t


def _xml_step(s):
    (name, v), = s.items()
    vec = lambda a: ", ".join(repr(float(x)) for x in np.ravel(a))  # noqa: E731
    if name == "translate":
        return f'<translate value="{vec(v)}"/>'
    if name == "rotate":
        return f'<rotate value="{vec(v["axis"])}" angle="{v["angle"]}"/>'
    if name == "scale":
        return f'<scale value="{vec(v)}"/>'
    if name == "lookat":
        return f'<lookat origin="{vec(v["origin"])}" target="{vec(v["target"])}" up="{vec(v["up"])}"/>'
    return f'<matrix value="{vec(v)}"/>'


def mitsuba_xml_matrices():
    """Each case as a rectangle whose XML <transform> lists the steps in reverse; its to_world read back."""
    import mitsuba as mi

    shapes = "".join(f'<shape type="rectangle" id="{name}"><transform name="to_world">'
                     + "".join(_xml_step(s) for s in reversed(steps)) + "</transform></shape>"
                     for name, steps in CASES.items())
    scene = mi.load_string(f'<scene version="3.0.0">{shapes}</scene>')
    params = mi.traverse(scene)
    return {name: np.array(params[f"{name}.to_world"].matrix, dtype=np.float64) for name in CASES}


@pytest.mark.parametrize("name", CASES)
def test_step_lists_give_mitsubas_matrices(name):
    assert np.allclose(parse_transform(CASES[name], "to_world"), MITSUBA[name], atol=2e-6)


@pytest.mark.parametrize("name", CASES)
def test_matrix_forms_agree_with_step_lists(name):
    m = MITSUBA[name]
    for form in (m.tolist(), m.ravel().tolist(), {"matrix": m.tolist()}, [{"matrix": m.tolist()}],
                 {"type": "transform", "matrix": m.ravel().tolist()}):
        assert np.allclose(parse_transform(form, "to_world"), m, atol=0)
    # Several steps in one mapping compose in the order written, like a list.
    if len(CASES[name]) > 1 and len({next(iter(s)) for s in CASES[name]}) == len(CASES[name]):
        merged = {k: v for s in CASES[name] for k, v in s.items()}
        assert np.allclose(parse_transform(merged, "to_world"), m, atol=2e-6)


def test_the_order_matters():
    """Copying an XML <transform> top to bottom into a step list gives another matrix."""
    steps = CASES["cornell_light"]
    assert not np.allclose(parse_transform(steps[::-1], "t"), MITSUBA["cornell_light"], atol=1e-3)


def test_shapes_land_where_mitsuba_puts_them():
    """Cubes placed by each step list: our triangles' bounds are those of Mitsuba's cube."""
    corners = np.array([[x, y, z, 1.0] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    objs = {name: {"type": "cube", "to_world": steps} for name, steps in CASES.items() if "lookat" not in name}
    s = load_scene_dict({"type": "scene", "sensor": {"type": "perspective", "fov": 40}, **objs})
    for sh in s.shapes:
        p = s.tri_p[sh.tri_start:sh.tri_start + sh.tri_count].reshape(-1, 3)
        w = corners @ MITSUBA[sh.name].T
        assert np.allclose(p.min(0), w[:, :3].min(0), atol=2e-6) and np.allclose(p.max(0), w[:, :3].max(0), atol=2e-6)


def test_recorded_matrices_are_mitsubas_chain_and_xml():
    pytest.importorskip("mitsuba")
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    xml = mitsuba_xml_matrices()
    for name, steps in CASES.items():
        chain = np.array(mitsuba_chain(steps).matrix, dtype=np.float64)
        assert np.allclose(chain, MITSUBA[name], atol=2e-6), name
        assert np.allclose(xml[name], MITSUBA[name], atol=2e-6), name
        # And ours, straight against Mitsuba's objects.
        assert np.allclose(parse_transform(steps, "to_world"), chain, atol=2e-6), name
        assert np.allclose(parse_transform(np.array(xml[name]).tolist(), "to_world"), xml[name], atol=0), name
