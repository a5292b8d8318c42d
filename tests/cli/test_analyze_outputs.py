"""``imunoise analyze --json/--html``: an output file appears whole or not at all, nothing left beside it."""

import os

import pytest

from tests.cli.conftest import run_analyze

run = run_analyze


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
