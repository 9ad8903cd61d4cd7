"""--sweep KEY=V1,V2,...: the variants (a product of the swept keys), their names, the checks
before any work, and render / compare sweeps into one folder with a sweep.json index."""

import json

import pytest

from nlnrc_style.errors import ConfigError
from training.cli import main
from training.sweeps import parse_sweeps, slug


def test_variants_are_the_product_in_the_order_given():
    v = parse_sweeps(["a=1,2", "b=[1,2],[3]"], {})
    assert v == [{"a": 1, "b": [1, 2]}, {"a": 1, "b": [3]}, {"a": 2, "b": [1, 2]}, {"a": 2, "b": [3]}]
    assert parse_sweeps([], {}) == [{}]
    assert parse_sweeps(["x.y=a,b c"], {}) == [{"x.y": "a"}, {"x.y": "b c"}]


@pytest.mark.parametrize("items,sets,msg", [
    (["a"], {}, "--sweep: expected KEY=V1,V2,..., got 'a'"),
    (["a="], {}, "--sweep: a: needs one or more values"),
    (["a=[1,"], {}, "cannot parse the values"),
    (["a=1,2"], {"a": 3}, "is given with --set too"),
    (["a=1", "a=2"], {}, "is swept twice"),
])
def test_bad_sweeps_are_refused_in_one_line(items, sets, msg):
    with pytest.raises(ConfigError) as e:
        parse_sweeps(items, sets)
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_names_are_file_safe_and_distinct():
    names = {slug(i, v) for i, v in enumerate(parse_sweeps(["styles.cel.levels=[0.1,0.3,0.9],[0.2,0.5,1]",
                                                            "render.seed=1,2"], {}))}
    assert len(names) == 4
    assert "00-levels-0.1_0.3_0.9_seed-1" in names
    assert all("/" not in n and " " not in n and "[" not in n for n in names)


def test_render_sweep_writes_every_variant_and_an_index(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["render", "cel-cornell", "--spp", "1", "--width", "16", "--height", "12", "--no-progress",
                 "--sweep", "styles.cel.levels=[0.1,0.3,0.9],[0.2,0.5,1.0]", "--out", str(out)]) == 0
    idx = json.loads((out / "sweep.json").read_text())
    assert idx["finished"] == idx["total"] == 2 and not idx["interrupted"]
    means = []
    for row in idx["variants"]:
        rep = json.loads(open(row["outputs"]["report"]).read())
        means.append(rep["image_mean_rgb"])
        cfg = (out / f"{row['name']}.config.yaml").read_text()
        assert str(row["variant"]["styles.cel.levels"][0]) in cfg
    assert means[0] != means[1]  # the swept value reached the render


def test_a_bad_variant_fails_before_any_render(tmp_path, capsys):
    out = tmp_path / "sw"
    # The second value is wrong (cel needs one more level than thresholds): nothing is rendered.
    assert main(["render", "cel-cornell", "--spp", "1", "--width", "8", "--height", "8", "--no-progress",
                 "--sweep", "styles.cel.levels=[0.1,0.3,0.9],[0.2,0.5]", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "styles.cel" in err
    assert not out.exists()
    assert main(["render", "cel-cornell", "--sweep", "render.seed=1,2", "--out", str(tmp_path / "x.exr")]) == 2
    assert "give a folder, not an .exr file" in capsys.readouterr().err


def test_compare_sweep_runs_one_compare_per_variant(tmp_path):
    out = tmp_path / "cs"
    assert main(["compare", "configs/cel-compare.yaml", "--set", "compare.reference_spp=1", "--set",
                 "compare.reference_inner_samples=[4]", "--set", "compare.exact_spp=[1]", "--set",
                 "compare.train_iterations=[1]", "--set", "compare.cached_spp=1", "--set",
                 "training.paths_per_iter=256", "--set", "training.batch_size=256", "--set",
                 "training.batches_per_iter=1", "--width", "8", "--height", "8", "--no-progress",
                 "--set", "compare.reference_control=false", "--sweep", "cache.network.n_neurons=16,32",
                 "--out", str(out)]) == 0
    idx = json.loads((out / "sweep.json").read_text())
    assert [r["variant"] for r in idx["variants"]] == [{"cache.network.n_neurons": 16},
                                                       {"cache.network.n_neurons": 32}]
    for r in idx["variants"]:
        rep = json.loads(open(r["report"]).read())
        assert [e["mode"] for e in rep["entries"]] == ["exact", "exact", "cached"]  # two exact curves
