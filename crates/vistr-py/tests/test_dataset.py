"""A dataset's runs as arrays, against the files read independently: encoder.csv and
truth.csv with numpy, the mask PNGs with matplotlib's decoder."""

import json

import numpy as np
import pytest

import vistr


def test_runs_are_the_files(cell):
    root = cell["data"]
    manifest = json.loads((root / "dataset.json").read_text())
    dataset = vistr.Dataset(root)
    assert len(dataset) == len(manifest["runs"])
    assert [r.id for r in dataset] == [r["id"] for r in manifest["runs"]]
    assert (dataset.height, dataset.width, dataset.joints) == (manifest["height"], manifest["width"], manifest["joints"])
    to_rad = np.pi / 180 if manifest["angle_unit"] == "deg" else 1.0
    from matplotlib.image import imread

    for run in [dataset["nominal-00"], dataset["replay-1cm-r1"], dataset[-1]]:
        folder = root / "runs" / run.id
        encoder = np.genfromtxt(folder / "encoder.csv", delimiter=",", names=True)
        assert np.allclose(run.times, encoder["time_s"], rtol=0, atol=1e-12)
        reported = np.stack([encoder[j] for j in manifest["joints"]], axis=1) * to_rad
        assert np.allclose(run.reported, reported, rtol=1e-12, atol=1e-12)
        truth = np.genfromtxt(folder / "truth.csv", delimiter=",", names=True)
        assert np.allclose(run.truth, np.stack([truth[j] for j in manifest["joints"]], axis=1) * to_rad, atol=1e-12)
        masks = run.masks()
        assert masks.shape == (len(run), dataset.height, dataset.width) and masks.dtype == bool
        pngs = sorted((folder / "masks").glob("*.png"))
        for k in [0, len(pngs) // 2, len(pngs) - 1]:
            assert np.array_equal(masks[k], imread(pngs[k]) != 0)
            assert np.array_equal(run.mask(k), masks[k])
    attack = dataset["replay-1cm-r1"]
    assert attack.kind == "attack" and attack.attack["type"] == "replay" and attack.split is None
    assert dataset["holdout-0"].split == "holdout"
    assert [r.id for r in dataset.fit_runs] == [r["id"] for r in manifest["runs"] if r.get("split") == "fit" and "fault" not in r]


def test_missing_and_broken_datasets_are_refused(tmp_path, cell):
    with pytest.raises(OSError):
        vistr.Dataset(tmp_path / "none")
    with pytest.raises(KeyError, match="no run"):
        vistr.Dataset(cell["data"]).run("nope")
    # One of the Rust reader's broken fixtures (fixtures/broken), refused with its message.
    from conftest import ROOT

    with pytest.raises(vistr.VistrError, match="problem"):
        vistr.Dataset(ROOT / "fixtures" / "broken" / "nan-angle", cache=False)
