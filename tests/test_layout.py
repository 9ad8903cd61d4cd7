"""The package layout: ``nlnrc_style.scene`` gives the scene model and the loader's entry points, and
every module imports on its own in a fresh interpreter (no import cycle, whichever comes first)."""

import os
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# bsdfs imports scene.params, and the scene loader imports bsdfs: each order must work.
FIRST_IMPORTS = ["import nlnrc_style.bsdfs", "import nlnrc_style.scene.params", "import nlnrc_style.scene",
                 "from nlnrc_style.scene import load_scene_dict", "import nlnrc_style.scene.loader",
                 "import nlnrc_style.interaction", "import nlnrc_style.render", "import training.cli"]


@pytest.mark.parametrize("statement", FIRST_IMPORTS)
def test_a_module_imports_first_in_a_fresh_interpreter(statement):
    r = subprocess.run([sys.executable, "-c", statement], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_the_scene_package_gives_the_model_and_the_loader():
    import nlnrc_style.scene as scene
    from nlnrc_style.scene import (
        UNBOUNDED_DEPTH,
        IntegratorSettings,
        Scene,
        load_scene_dict,
        loader,
        model,
        read_config_file,
    )

    assert Scene is model.Scene and IntegratorSettings is model.IntegratorSettings
    assert UNBOUNDED_DEPTH == model.UNBOUNDED_DEPTH == IntegratorSettings().depth_bound
    assert load_scene_dict is loader.load_scene_dict and read_config_file is loader.read_config_file
    for name in scene.__all__:
        assert getattr(scene, name) is not None
    with pytest.raises(AttributeError):
        scene.no_such_name  # noqa: B018
