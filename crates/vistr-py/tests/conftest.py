"""What the tests share: the repository's fixtures, the `vistr` command line, and a small
simulated cell fitted and detected by it (the same as the Rust watch tests' fixture:
crates/vistr/tests/common/mod.rs)."""

import csv
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
#: The attack run streamed: it alarms, so the alarm columns are exercised.
RUN = "injection-step-r1"


def vistr_bin() -> Path:
    """The `vistr` binary: $VISTR_BIN, or the workspace's debug build (built if absent)."""
    if "VISTR_BIN" in os.environ:
        return Path(os.environ["VISTR_BIN"])
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    binary = target / "debug" / "vistr"
    if not binary.exists():
        subprocess.run(["cargo", "build", "-p", "vistr"], cwd=ROOT, check=True)
    return binary


def run_vistr(*args) -> str:
    done = subprocess.run([str(vistr_bin()), *map(str, args)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout


@pytest.fixture(scope="session")
def cell(tmp_path_factory):
    """The small preset (seed 7), `vistr fit --threshold calibrated`, and `vistr detect`'s
    rows for RUN."""
    folder = tmp_path_factory.mktemp("cell")
    data, model, out = folder / "cell", folder / "cell.vmodel", folder / "offline.csv"
    run_vistr("simulate", "--preset", "small", "--seed", "7", "--out", data)
    run_vistr("fit", "--data", data, "--out", model, "--threshold", "calibrated")
    run_vistr("detect", "--model", model, "--data", data, "--run", RUN, "--out", out)
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    return {"data": data, "model": model, "rows": rows, "folder": folder}


@pytest.fixture(scope="session")
def gp_golden():
    """fixtures/gp/golden.json of vistr-gp (written by its make_golden.py with numpy/scipy)."""
    import json

    with open(ROOT / "crates" / "vistr-gp" / "fixtures" / "gp" / "golden.json") as f:
        return json.load(f)
