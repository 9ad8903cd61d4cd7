"""Shared fixtures: small scenes built from dicts."""

from __future__ import annotations

import copy
import os

import numpy as np
import pytest

from nlnrc_style.render import BUILTIN_DIR
from nlnrc_style.scene.loader import load_scene_dict, read_config_file

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="session")
def cornell_dict():
    return read_config_file(os.path.join(BUILTIN_DIR, "cornell-box.yaml"))


def cornell(d, width=16, height=16, spp=4, **integ):
    d = copy.deepcopy(d)
    d["sensor"]["film"]["width"] = width
    d["sensor"]["film"]["height"] = height
    d["sensor"]["sampler"]["sample_count"] = spp
    d["integrator"].update(integ)
    return load_scene_dict(d)


def camera(origin, target, fov=40.0, w=8, h=8, spp=16, up=(0, 1, 0), **kw):
    return {"type": "perspective", "fov": fov, "to_world": {"lookat": {"origin": list(origin), "target": list(target),
                                                                       "up": list(up)}},
            "sampler": {"type": "independent", "sample_count": spp},
            "film": {"type": "hdrfilm", "width": w, "height": h}, **kw}


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
