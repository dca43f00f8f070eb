"""The README's walk-through runs: its section's `sh` blocks (the `vistr` command line, with
`cargo run --release -p vistr --` standing for the built binary) and then its `python`
blocks in one namespace, in a fresh folder, with matplotlib's Agg backend."""

import os
import re
import shlex
import subprocess
from pathlib import Path

from conftest import vistr_bin

README = Path(__file__).resolve().parents[1] / "README.md"
CLI = "cargo run --release -p vistr --"


def walk_through():
    """The fenced blocks of the README's "Walk-through" section, as (language, code)."""
    text = README.read_text()
    section = text.split("\n## Walk-through\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```(\w+)\n(.*?)```", section, flags=re.S)


def test_the_walk_through_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    blocks = walk_through()
    assert [lang for lang, _ in blocks].count("python") >= 5
    namespace = {"__name__": "__readme__"}
    for lang, code in blocks:
        if lang == "sh":
            for line in filter(None, map(str.strip, code.splitlines())):
                assert line.startswith(CLI), f"the walk-through's shell lines run vistr only: {line}"
                args = shlex.split(line[len(CLI) :])
                subprocess.run([str(vistr_bin()), *args], check=True, capture_output=True)
        else:
            assert lang == "python", lang
            exec(compile(code, str(README), "exec"), namespace)
    assert (tmp_path / "replay.png").stat().st_size > 10_000
    # What the walk-through shows holds: the replay is alarmed after its onset.
    alarms, onset = namespace["alarms"], namespace["onset"]
    assert alarms[onset:].mean() > 0.5 and alarms[:onset].mean() < 0.05
