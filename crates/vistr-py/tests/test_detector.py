"""The detector from Python against the command line: `vistr detect`'s statistics on the
small preset, fits from a folder and from arrays, checkpoints pickled mid-run, the GIL
released during pushes."""

import pickle
import re
import threading
import time

import numpy as np
import pytest

import vistr
from conftest import RUN


def csv_value(x):
    """A value as `vistr detect` writes it (6 decimals, empty when absent)."""
    return "" if np.isnan(x) else f"{x:.6f}"


@pytest.fixture(scope="module")
def run(cell):
    r = vistr.Dataset(cell["data"])[RUN]
    return {"masks": r.masks(), "reported": r.reported, "times": r.times}


def test_push_many_gives_vistr_detect_s_statistics(cell, run):
    detector = vistr.Detector.load(cell["model"])
    out = detector.stream().push_many(run["masks"], run["reported"], run["times"])
    rows = cell["rows"]
    assert len(rows) == len(out["statistic"]) == len(run["times"])
    assert [r["statistic"] for r in rows] == [csv_value(x) for x in out["statistic"]]
    assert [r["threshold"] for r in rows] == [f"{x:.6f}" for x in out["threshold"]]
    assert [int(r["alarm"]) for r in rows] == out["alarm"].astype(int).tolist()
    assert [r["degraded_reason"] for r in rows] == out["degraded_reason"].tolist()
    assert [int(r["phase"]) for r in rows] == out["phase"].tolist()
    assert [int(r["cycle"]) for r in rows] == out["cycle"].tolist()
    names = detector.joints
    top = [names[j] if j >= 0 else "" for j in out["top_joint"]]
    assert [r["top_joint"] for r in rows] == top
    residual = [csv_value(x) for x in np.degrees(out["residual"][:, 0])]
    assert [r[f"residual_deg_{names[0]}"] for r in rows] == residual
    assert out["alarm"].any(), "the injection alarms"
    # Contributions sum to the statistic.
    tested = ~np.isnan(out["statistic"])
    assert np.allclose(out["contributions"][tested].sum(axis=1), out["statistic"][tested])


def test_push_one_frame_at_a_time_is_push_many(cell, run):
    detector = vistr.Detector.load(cell["model"])
    many = detector.stream().push_many(run["masks"], run["reported"], run["times"])
    stream = detector.stream()
    for k in range(len(run["times"])):
        report = stream.push(run["masks"][k], run["reported"][k], run["times"][k])
        assert report.frame == many["frame"][k]
        assert (report.statistic if report.statistic is not None else np.nan) == pytest.approx(
            many["statistic"][k], abs=0, nan_ok=True
        )
        assert report.alarm == many["alarm"][k]
        assert (report.degraded_reason or "") == many["degraded_reason"][k]
        if report.contributions is not None:
            assert np.array_equal(report.contributions, many["contributions"][k])
            assert report.top_joint == many["top_joint"][k]
    assert stream.frames == len(run["times"])


def test_a_fit_from_the_folder_and_from_arrays_is_the_command_line_s(cell, run):
    cli = vistr.Detector.load(cell["model"])
    want = cli.stream().push_many(run["masks"], run["reported"], run["times"])
    folder = vistr.Detector.fit(cell["data"], threshold="calibrated")
    assert folder.threshold == cli.threshold
    assert (folder.estimator, folder.residuals, folder.accumulation) == ("tr", "phase", "cusum")
    got = folder.stream().push_many(run["masks"], run["reported"], run["times"])
    assert np.array_equal(got["statistic"], want["statistic"], equal_nan=True)
    dataset = vistr.Dataset(cell["data"])
    fit_runs = dataset.fit_runs
    arrays = vistr.Detector.fit_arrays(
        [r.masks() for r in fit_runs],
        [r.reported for r in fit_runs],
        joints=dataset.joints,
        fps=dataset.fps,
        run_ids=[r.id for r in fit_runs],
        threshold="calibrated",
    )
    assert arrays.fit_runs == [r.id for r in fit_runs] == cli.fit_runs
    got = arrays.stream().push_many(run["masks"], run["reported"], run["times"])
    assert np.array_equal(got["statistic"], want["statistic"], equal_nan=True)


def test_a_checkpoint_pickled_mid_run_resumes_exactly(cell, run):
    detector = vistr.Detector.load(cell["model"])
    whole = detector.stream().push_many(run["masks"], run["reported"], run["times"])
    half = len(run["times"]) // 2
    stream = detector.stream()
    stream.push_many(run["masks"][:half], run["reported"][:half], run["times"][:half])
    revived = pickle.loads(pickle.dumps(stream))
    assert isinstance(revived, vistr.Stream) and revived.frames == half
    rest = revived.push_many(run["masks"][half:], run["reported"][half:], run["times"][half:])
    for key in ["statistic", "alarm", "phase", "contributions"]:
        assert np.array_equal(rest[key], whole[key][half:], equal_nan=True), key
    # The same through the bytes, and the original stream goes on unchanged.
    resumed = vistr.Stream.resume(detector, stream.checkpoint())
    again = resumed.push_many(run["masks"][half:], run["reported"][half:], run["times"][half:])
    assert np.array_equal(again["statistic"], rest["statistic"], equal_nan=True)
    # A checkpoint file.
    stream.save_checkpoint(cell["folder"] / "stream.ckpt")
    loaded = vistr.Stream.load_checkpoint(detector, cell["folder"] / "stream.ckpt")
    assert loaded.frames == half


def test_checkpoints_of_another_model_and_damaged_ones_are_refused(cell, run):
    detector = vistr.Detector.load(cell["model"])
    other = vistr.Detector.fit(cell["data"], threshold="chi2")
    saved = detector.stream().checkpoint()
    with pytest.raises(vistr.VistrError, match="another model"):
        vistr.Stream.resume(other, saved)
    with pytest.raises(vistr.VistrError):
        vistr.Stream.resume(detector, saved[: len(saved) // 2])


def test_a_detector_pickles_and_saves_as_its_model_file(cell, tmp_path):
    detector = vistr.Detector.load(cell["model"])
    again = pickle.loads(pickle.dumps(detector))
    assert again.fingerprint == detector.fingerprint
    assert vistr.Detector.from_bytes(detector.to_bytes()).fingerprint == detector.fingerprint
    detector.save(tmp_path / "copy.vmodel")
    assert vistr.Detector.load(tmp_path / "copy.vmodel").fingerprint == detector.fingerprint
    assert detector.sigma.shape == (6, 6) and detector.joints == ["s", "l", "u", "r", "b", "t"]
    with pytest.raises(FileNotFoundError, match="nothing.vmodel"):
        vistr.Detector.load(tmp_path / "nothing.vmodel")


def test_stream_inputs_are_refused_with_the_expected_shape(cell, run):
    stream = vistr.Detector.load(cell["model"]).stream()
    masks, reported, times = run["masks"], run["reported"], run["times"]
    with pytest.raises(ValueError, match=re.escape("mask: expected a bool or uint8 array of shape (120, 160), got shape (160, 120)")):
        stream.push(masks[0].T, reported[0], times[0])
    with pytest.raises(ValueError, match=re.escape("angles: expected a float array of shape (6,), got shape (5,)")):
        stream.push(masks[0], reported[0][:5], times[0])
    with pytest.raises(ValueError, match=re.escape("times: expected a float array of shape (10,), got shape (9,)")):
        stream.push_many(masks[:10], reported[:10], times[:9])
    with pytest.raises(ValueError, match="got dtype float32"):
        stream.push(masks[0].astype(np.float32), reported[0], times[0])
    assert stream.frames == 0, "a refused frame is not pushed"
    # A transposed view of the right shape is read in its logical order; uint8 is bool.
    view = np.ascontiguousarray(masks[0].T).T
    first = stream.push(view, list(reported[0]), times[0])
    same = vistr.Detector.load(cell["model"]).stream().push(masks[0].astype(np.uint8), reported[0], times[0])
    assert first.statistic == same.statistic and np.array_equal(first.residual, same.residual)
    # What the stream itself refuses is a degraded frame, as in Rust.
    nan = reported[1].copy()
    nan[2] = np.nan
    report = stream.push(masks[1], nan, times[1])
    assert report.degraded and report.degraded_reason == "non_finite_angle" and not report.alarm
    assert "joint 2" in report.degraded_message


def test_fit_keywords_are_checked(cell):
    with pytest.raises(TypeError, match="unexpected keyword argument thresold"):
        vistr.Detector.fit(cell["data"], thresold="chi2")
    with pytest.raises(ValueError, match="paper=True fixes residuals"):
        vistr.Detector.fit(cell["data"], paper=True, residuals="iid")
    with pytest.raises(ValueError, match="cusum and glr cannot be given together"):
        vistr.Detector.fit(cell["data"], cusum=0.5, glr=20)
    with pytest.raises(vistr.VistrError, match="alpha"):
        vistr.Detector.fit(cell["data"], alpha=2.0)
    with pytest.raises(ValueError, match="clean: .*median"):
        vistr.Detector.fit(cell["data"], clean="median4")
    with pytest.warns(UserWarning, match="frame-indexed residual model"):
        mvgp = vistr.Detector.fit(cell["data"], residuals="mvgp", cusum=0.5, threshold="chi2")
    assert (mvgp.residuals, mvgp.accumulation, mvgp.threshold_rule) == ("mvgp", "cusum", "chi2")
    with pytest.raises(FileNotFoundError):
        vistr.Detector.fit(cell["folder"] / "no-such-cell")


def test_the_gil_is_released_during_a_push(cell, run):
    """Another thread keeps running Python while push_many works in Rust: its longest
    pause is far shorter than the call (a held GIL would pause it for the whole call)."""
    detector = vistr.Detector.load(cell["model"])
    period = run["times"][1] - run["times"][0]

    def watch(reps):
        """The call's length and the other thread's longest pause during it."""
        masks = np.concatenate([run["masks"]] * reps)
        reported = np.concatenate([run["reported"]] * reps)
        times = np.arange(len(masks)) * period
        span = {}

        def work():
            start = time.perf_counter()
            detector.stream().push_many(masks, reported, times)
            span["call"] = time.perf_counter() - start

        worker = threading.Thread(target=work)
        longest, last = 0.0, time.perf_counter()
        worker.start()
        while worker.is_alive():
            now = time.perf_counter()
            longest, last = max(longest, now - last), now
        worker.join()
        return longest, span

    # A call long enough that a held GIL would show, on a fast machine or a slow one.
    reps = 4
    longest, span = watch(reps)
    while span["call"] < 0.2 and reps < 256:
        reps *= 2
        longest, span = watch(reps)
    assert longest < 0.5 * span["call"], (longest, span)
