"""`datagen report`: the dataset card loads in headless Chromium with every figure drawn."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from datagen.cli import app

runner = CliRunner()


def _chromium() -> str | None:
    return next((c for c in ("chromium", "chromium-browser", "google-chrome")
                 if shutil.which(c)), None)


def _screenshot(browser: str, page: Path, png: Path) -> np.ndarray:
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu",
                    "--hide-scrollbars", "--window-size=1280,4200",
                    f"--screenshot={png}", page.as_uri()],
                   check=True, capture_output=True, timeout=120)
    img = cv2.imread(str(png))
    assert img is not None
    return img


def _plot_pixels(img: np.ndarray) -> int:
    """Pixels of matplotlib's first colour (C0, #1f77b4): the bars of every plot."""
    return int((np.abs(img.astype(int) - (180, 119, 31)).max(axis=2) < 12).sum())


@pytest.fixture(scope="module")
def card(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("report")
    res = runner.invoke(app, ["render", "--out", str(root / "ds"), "--scenes", "2", "--views",
                              "3", "--resolution", "320x240"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["report", str(root / "ds"), "--out", str(root / "card")])
    assert res.exit_code == 0, res.output
    return root / "card"


def test_the_card_has_each_section(card):
    page = (card / "index.html").read_text()
    for title in ("Instances per object", "Instances per part", "Instances per affordance",
                  "Visibility and instance size", "Camera coverage", "Scene content",
                  "Contact sheet", "Manifest", "datagen render"):
        assert title in page, title
    for fig in ("counts_objects.png", "instances.png", "cameras.png", "content.png",
                "viewpoints.png", "contact_sheet.png"):
        assert (card / fig).is_file() and f'src="{fig}"' in page


def test_the_card_renders_in_headless_chromium(card, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium here (.ci/setup.sh dev installs Debian's)")
    shot = _screenshot(browser, card / "index.html", tmp_path / "card.png")
    assert _plot_pixels(shot) > 20_000  # the plots' bars are on the page
    broken = tmp_path / "broken"
    shutil.copytree(card, broken)
    for p in broken.glob("*.png"):
        p.unlink()
    assert _plot_pixels(_screenshot(browser, broken / "index.html", tmp_path / "b.png")) < 500
    sheet = cv2.imread(str(card / "contact_sheet.png"))
    assert sheet.std() > 20  # images, not a blank tile


def test_report_refuses_a_folder_that_is_not_an_output(tmp_path):
    res = runner.invoke(app, ["report", str(tmp_path), "--out", str(tmp_path / "card")])
    assert res.exit_code == 2 and "no dataset.json" in res.output


def test_pair_twins_are_counted_once_and_no_seed_shows_as_none(tmp_path):
    """--preset pair writes each view twice with identical labels: the card counts each
    instance once; a parts-from-poses-like manifest without a seed shows no `seed None`."""
    import json

    ds = tmp_path / "ds"
    res = runner.invoke(app, ["render", "--preset", "pair", "--out", str(ds), "--scenes", "1",
                              "--views", "2", "--resolution", "64x48"])
    assert res.exit_code == 0, res.output
    coco = json.loads((ds / "coco/objects.json").read_text())
    man = json.loads((ds / "dataset.json").read_text())
    man["seed"] = None
    (ds / "dataset.json").write_text(json.dumps(man))
    res = runner.invoke(app, ["report", str(ds), "--out", str(tmp_path / "card")])
    assert res.exit_code == 0, res.output
    page = (tmp_path / "card/index.html").read_text()
    half = len(coco["annotations"]) // 2
    assert len(coco["images"]) == 4 and half > 0
    assert f"<th>object instances</th><td>{half}</td>" in page
    assert "2 PR/DR pairs with identical labels" in page
    assert "<th>seed</th>" not in page
