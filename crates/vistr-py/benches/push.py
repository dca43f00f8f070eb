"""`Stream.push` of a 480 x 640 bool mask from Python, per frame, against the Rust stream.

Simulates the paper's cell with a short run list (six nominal fit runs and one holdout run
of two cycles, about 1,270 frames), fits vistr's default detector and the paper's on it
(chi2 thresholds: the threshold does not change a push's cost), then times
`push` frame by frame (and `push_many`) over the holdout run, best of 5 passes.

Two cases of `push`: masks read from the run's array (390 MB, so each one comes from main
memory; packing it into bits is then bound by memory bandwidth, about 15 us), and a mask
just written, as a tracker in the same process hands it over (copied into one buffer before
each push, that copy not timed; it is then in cache).

    python3 crates/vistr-py/benches/push.py [--vistr target/release/vistr] [--keep DIR]

Beside each, the Rust stream's own `push` on the same frames, masks packed beforehand
(`vistr._vistr._rust_push_seconds`), measured in the same process and passes; criterion's
`detector/stream_cycle_default` and `detector/stream_cycle` in docs/performance.md are
the same loop.
"""

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import vistr

ROOT = Path(__file__).resolve().parents[3]


def simulate(binary, out):
    config = json.loads(subprocess.run([binary, "simulate", "--print-config", "--preset", "paper"], check=True,
                                       capture_output=True, text=True).stdout)
    fit = [r for r in config["runs"] if r["id"].startswith("nominal-")][:6]
    holdout = {"id": "holdout-0", "cycles": 2, "kind": {"nominal": {"split": "holdout"}}}
    config["runs"] = fit + [holdout]
    path = Path(out).with_suffix(".json")
    path.write_text(json.dumps(config))
    subprocess.run([binary, "simulate", "--config", path, "--out", out, "--seed", "0"], check=True, capture_output=True)


def per_frame(detector, masks, reported, times, repeats=5):
    best_push, best_fresh, best_many, best_rust = np.inf, np.inf, np.inf, np.inf
    fresh = np.empty_like(masks[0])
    for _ in range(repeats):
        best_rust = min(best_rust, vistr._vistr._rust_push_seconds(detector, masks, reported, times))
        push = detector.stream().push
        start = time.perf_counter()
        for k in range(len(times)):
            push(masks[k], reported[k], times[k])
        best_push = min(best_push, (time.perf_counter() - start) / len(times))
        push = detector.stream().push
        spent = 0.0
        for k in range(len(times)):
            np.copyto(fresh, masks[k])
            start = time.perf_counter()
            push(fresh, reported[k], times[k])
            spent += time.perf_counter() - start
        best_fresh = min(best_fresh, spent / len(times))
        start = time.perf_counter()
        detector.stream().push_many(masks, reported, times)
        best_many = min(best_many, (time.perf_counter() - start) / len(times))
    return best_push, best_fresh, best_many, best_rust


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--vistr", default=str(ROOT / "target" / "release" / "vistr"))
    parser.add_argument("--keep", help="simulate into (or reuse) this folder")
    args = parser.parse_args()
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp()) / "cell"
    if not (folder / "dataset.json").exists():
        simulate(args.vistr, str(folder))
    dataset = vistr.Dataset(folder)
    run = dataset["holdout-0"]
    masks, reported, times = run.masks(), run.reported, run.times
    print(f"{len(times)} frames of {masks.shape[1]} x {masks.shape[2]} ({masks.dtype})")
    for name, settings in [("vistr's default", {}), ("the paper's", {"paper": True})]:
        detector = vistr.Detector.fit(folder, threshold="chi2", **settings)
        push, fresh, many, rust = per_frame(detector, masks, reported, times)
        print(
            f"{name:16} Python push {push * 1e6:5.1f} us/frame ({push / rust:.2f}x), of a just-written mask "
            f"{fresh * 1e6:5.1f} ({fresh / rust:.2f}x), push_many {many * 1e6:5.1f}; "
            f"Rust DetectorStream::push on packed masks {rust * 1e6:5.1f} us/frame"
        )


if __name__ == "__main__":
    main()
