"""``imunoise analyze --json/--html``: an output file appears whole or not at all, nothing left beside it."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from analysis import io
from analysis.simulate import static_recording

BIN = Path(sys.executable).with_name("imunoise")


def run(*args):
    env = dict(os.environ)
    env.pop("IMUNOISE_DEBUG", None)
    return subprocess.run([str(BIN), "analyze", *map(str, args)], capture_output=True, text=True, env=env,
                          timeout=300)


@pytest.fixture(scope="module")
def csv_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("out") / "static.csv"
    io.write(static_recording(600, 100.0, seed=5), p)
    return p


@pytest.mark.parametrize("flag", ["--json", "--html"])
def test_unwritable_output_leaves_nothing_behind(csv_file, tmp_path, flag):
    # the target is a directory: the write fails at the rename; no temporary file may be left
    target = tmp_path / "out"
    target.mkdir()
    r = run(csv_file, "-q", flag, target)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("imunoise: error:") and str(target) in lines[0]
    assert ".tmp" not in lines[0]  # names the file asked for, not a temporary name
    assert sorted(os.listdir(tmp_path)) == ["out"] and os.listdir(target) == []


def test_missing_directory_names_the_output(csv_file, tmp_path):
    target = tmp_path / "no" / "a.json"
    r = run(csv_file, "-q", "--json", target)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert str(target) in r.stderr and ".tmp" not in r.stderr


def test_outputs_replace_old_content_whole(csv_file, tmp_path):
    j, h = tmp_path / "a.json", tmp_path / "a.html"
    j.write_text("old"), h.write_text("old")
    r = run(csv_file, "-q", "--json", j, "--html", h)
    assert r.returncode == 0, r.stderr
    import json

    assert json.loads(j.read_text())["schema"] == "imunoise.analysis/1"
    assert h.read_text().startswith("<!DOCTYPE html>") and h.read_text().rstrip().endswith("</html>")
    assert sorted(os.listdir(tmp_path)) == ["a.html", "a.json"]
