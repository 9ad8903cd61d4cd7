"""The compare report as a reader sees it: rendered by headless Chromium (Debian's package, which
``make test`` installs), driven by Playwright, at a laptop's window size."""

import os

import numpy as np
import pytest

from training.compare import html_report, verdicts
from training.diagnostics import i_diagnosis, inner_maps, regions, summary

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]


def _imgs(rng, I, noise):
    """A render's images with the inner_I channels of I (H, W, 3) plus noise."""
    H, W, _ = I.shape
    Ii = I + noise * rng.standard_normal(I.shape)
    lum = Ii @ np.array([0.2126, 0.7152, 0.0722])
    return {"rgb": np.floor(Ii * 4) / 4, "inner_I_r": Ii[..., 0], "inner_I_g": Ii[..., 1], "inner_I_b": Ii[..., 2],
            "inner_I_lum2": lum**2 + noise, "inner_I_w": np.ones((H, W)), "shape_id": np.zeros((H, W), np.int64)}


def _report():
    rng = np.random.default_rng(1)
    H = W = 48
    y, x = np.mgrid[0:H, 0:W] / H
    I = np.stack([x, y, 0.5 * (x + y)], -1) * 0.8 + 0.1
    ref = _imgs(rng, I, 0.0)
    ref["shape_id"][:, W // 2:] = 1
    entries = []
    for ns, t0 in (([16], 1.0), ([64], 4.0)):
        for k, spp in enumerate((1, 4, 16)):
            im = _imgs(rng, I, 0.05 / (k + 1))
            err = 0.02 / 4**k / (1 + (ns == [64]))
            entries.append({"mode": "exact", "inner_samples": ns, "spp": spp, "seconds": t0 * 4**k,
                            "rel_mse": err, "rel_mse_off_emitters": 0.8 * err, "image": f"e{ns[0]}-{spp}.png",
                            "_img": im["rgb"], "_imgs": im})
    for it, t in ((50, 10.0), (100, 20.0)):
        im = _imgs(rng, I, 0.01)
        d = summary(i_diagnosis(inner_maps(im), inner_maps(ref), im["rgb"], ref["rgb"]))
        entries.append({"mode": "cached", "iterations": it, "spp": 16, "seconds": t, "rel_mse": 0.0005 / (it / 50),
                        "rel_mse_off_emitters": 0.0004 / (it / 50),
                        "image": f"c{it}.png", "ratio_to_exact": 0.2, "ratio_by_exact_setting": {"[16]": 0.1,
                                                                                                "[64]": 0.2},
                        "i_diagnosis": d, "_img": im["rgb"], "_imgs": im})
    maps = {m: i_diagnosis(inner_maps(e["_imgs"]), inner_maps(ref), e["_img"], ref["rgb"])
            for m, e in (("exact", entries[5]), ("cached", entries[-1]))}
    errs = {m: d["styled_err"] for m, d in maps.items()}
    diag = {"_maps": maps, **{m: summary(d) for m, d in maps.items()},
            "regions": regions(ref["shape_id"], ["walls", "sphere"], ["diffuse", "roughconductor"], [1.0, 0.2],
                               errs, maps["cached"])}
    report = {"config": "configs/toon-metal-compare.yaml", "width": W, "height": H,
              "reference": {"spp": 32, "inner_samples": [1024], "seconds": 270.0},
              "crossover_seconds": 10.0, "quarter_error_seconds": 20.0,
              "by_exact_setting": {"[16]": {"crossover_seconds": 10.0, "quarter_error_seconds": 10.0},
                                   "[64]": {"crossover_seconds": 10.0, "quarter_error_seconds": None}}}
    report["off_emitters"] = {k: v for k, v in report.items() if k in ("crossover_seconds", "quarter_error_seconds",
                                                                  "by_exact_setting")}
    return report, entries, ref["rgb"], diag


def test_verdicts_read_the_report():
    report, entries, _, _ = _report()
    v = verdicts(report, entries)
    assert [r["against"] for r in v] == ["best exact curve at each time", "exact, N_d = [16]",
                                         "exact, N_d = [64]"] * 2
    assert v[0]["quarter_from"] == 20.0 and v[2]["quarter_from"] is None
    # The lowest ratio against N = 16 alone: cached 0.00025 at 20 s against exact 0.02 / 4^k at t = 4^k.
    from training.compare import exact_at

    cached = [e for e in entries if e["mode"] == "cached"]
    r = [e["rel_mse"] / exact_at(entries, e["seconds"], (16,)) for e in cached]
    assert v[1]["best_ratio"] == pytest.approx(min(r)) and v[1]["best_ratio_at"] == cached[int(np.argmin(r))]["seconds"]
    # The rows off the emitters use those errors.
    rt = [e["rel_mse_off_emitters"] / exact_at(entries, e["seconds"], (16,), "rel_mse_off_emitters") for e in cached]
    assert v[4]["metric"].startswith("relMSE off the emitters") and v[4]["best_ratio"] == pytest.approx(min(rt))


def test_report_page_layout_in_headless_chromium(tmp_path):
    assert os.path.exists(CHROMIUM), f"{CHROMIUM} missing: `make test` installs Debian's chromium package"
    from playwright.sync_api import sync_playwright

    report, entries, ref, diag = _report()
    page_html = html_report(report, entries, ref, diag)
    # What the reader reads first: no repr of a dict, the verdicts in words.
    assert "{'" not in page_html and "not in the measured range" in page_html
    path = tmp_path / "report.html"
    path.write_text(page_html)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(path.as_uri())
        shot = tmp_path / "report.png"
        page.screenshot(path=str(shot))
        # Every image decoded, none overflowing the window sideways.
        sizes = page.eval_on_selector_all("img", "els => els.map(e => [e.naturalWidth,"
                                                 " e.getBoundingClientRect().right])")
        assert len(sizes) >= 12 and all(w > 0 for w, _ in sizes)
        assert page.evaluate("document.documentElement.scrollWidth") <= 1280
        assert all(right <= 1280 for _, right in sizes)
        # The verdict table is above the fold, right under the title, with one row per verdict.
        box = page.locator("#verdicts").bounding_box()
        assert box is not None and box["y"] + box["height"] < 800
        assert page.locator("#verdicts tr").count() == 1 + 6  # relMSE and off the emitters: best curve + 2 settings
        assert page.locator("h1").bounding_box()["y"] < box["y"]
        # Figures do not overlap.
        figs = page.eval_on_selector_all("figure", "els => els.map(e => { const r = e.getBoundingClientRect();"
                                                   " return [r.left, r.top, r.right, r.bottom]; })")
        for i, a in enumerate(figs):
            for b in figs[i + 1:]:
                assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1], (a, b)
        # The diagnosis section is on the page with its maps and its region table.
        assert page.get_by_text("Where the cached error comes from").is_visible()
        assert page.get_by_text("cached I bias, luminance", exact=False).count() == 1
        browser.close()
    from PIL import Image

    img = np.asarray(Image.open(shot).convert("L"), np.float64)
    assert img.shape == (800, 1280)
    # The table region of the screenshot holds text (dark pixels), not a blank page.
    y0, y1 = int(box["y"]), int(box["y"] + box["height"])
    assert (img[y0:y1, int(box["x"]):int(box["x"] + box["width"])] < 100).mean() > 0.01


def test_emitter_margin_mask_and_the_error_off_it():
    from training.compare import emitter_margin_mask, rel_mse, rel_mse_off

    sid = np.zeros((10, 12), np.int64)
    sid[0, 4:6] = 2  # an emitter seen at the top
    sid[9, :] = -1  # misses
    m = emitter_margin_mask(sid, np.array([-1, -1, 0]), margin=2)
    want = np.zeros_like(m)
    want[0:3, 2:8] = True
    assert np.array_equal(m, want)
    ref = np.full((10, 12, 3), 0.1)
    img = ref.copy()
    img[1, 5] = 18.0  # a sample that hit the light beside it
    assert rel_mse(img, ref) > 100 * rel_mse_off(img, ref, m) and rel_mse_off(img, ref, m) == 0.0
    img[5, 5] = 0.2
    assert rel_mse_off(img, ref, m) == pytest.approx(0.01 / 0.02 / (120 - m.sum()))


def test_regions_keep_the_emitter_margin_apart():
    sid = np.zeros((6, 6), np.int64)
    sid[:, 3:] = 1
    apart = np.zeros((6, 6), bool)
    apart[0, :] = True
    err = {"cached": np.where(apart, 10.0, 1.0), "exact": np.ones((6, 6))}
    rows = regions(sid, ["walls", "light"], ["diffuse", "diffuse"], [1.0, 1.0], err, None, apart, "beside")
    by = {r["region"]: r for r in rows}
    assert set(by) == {"walls", "light", "beside"} and by["beside"]["pixels"] == 6 and by["walls"]["pixels"] == 15
    assert rows[0]["region"] == "beside" and by["beside"]["cached_share"] == pytest.approx(60 / 90)
    assert sum(r["exact_share"] for r in rows) == pytest.approx(1.0)
