"""``imunoise analyze`` end to end, as a user runs it (a real subprocess)."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from imunoise.analysis import io
from imunoise.analysis.simulate import static_recording

BIN = Path(sys.executable).with_name("imunoise")


def run(*args, cwd=None):
    env = dict(os.environ)
    env.pop("IMUNOISE_DEBUG", None)
    return subprocess.run([str(BIN), "analyze", *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300)


@pytest.fixture(scope="module")
def csv_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    p = d / "static.csv"
    io.write(static_recording(1200, 100.0, seed=21), p)
    return p


def test_table_json_and_html(csv_file, tmp_path):
    j, h = tmp_path / "a.json", tmp_path / "a.html"
    r = run(csv_file, "--json", j, "--html", h)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    for unit in ("deg/sqrt(h)", "deg/h", "deg/h/sqrt(h)", "ug/sqrt(Hz)", "ug", "m/s/sqrt(h)", "rad/s/sqrt(Hz)"):
        assert unit in out, unit
    for ch in ("gx", "gy", "gz", "ax", "ay", "az"):
        assert re.search(rf"^{ch} \((gyro|accel)", out, re.M)
    assert out.count(" fit ") >= 30 and out.count(" slope ") >= 30
    assert "Traceback" not in r.stderr
    doc = json.loads(j.read_text())
    assert doc["schema"] == "imunoise.analysis/1" and set(doc["channels"]) == {"gx", "gy", "gz", "ax", "ay", "az"}
    html = h.read_text()
    assert html.startswith("<!DOCTYPE html>")
    assert not re.search(r'<script[^>]+src="https?://', html)
    assert "Plotly.newPlot" in html and "adev-gx" in html and len(html) > 1_000_000  # plotly.js inline


def test_channels_trim_and_json_to_stdout(csv_file):
    r = run(csv_file, "--channels", "gx,ay", "--trim-warmup", "--json", "-")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert list(doc["channels"]) == ["gx", "ay"]


@pytest.mark.parametrize(
    "name,content",
    [
        ("empty.csv", b""),
        ("text.csv", b"t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n0.01,1,x,3,4,5,6\n"),
        ("garbage.csv", bytes(range(256)) * 8),
    ],
)
def test_bad_input_one_line_error(tmp_path, name, content):
    p = tmp_path / name
    p.write_bytes(content)
    r = run(p, "--json", tmp_path / "o.json")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr + r.stdout
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and name in lines[0] and lines[0].startswith("imunoise: error:")
    assert not (tmp_path / "o.json").exists()


def test_missing_file_and_missing_calibration(tmp_path, csv_file):
    r = run(tmp_path / "nope.csv")
    assert r.returncode == 2 and "nope.csv" in r.stderr and "Traceback" not in r.stderr
    r = run(csv_file, "--calibration", tmp_path / "cal.json")
    assert r.returncode == 2 and "cal.json" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_progress_bar_on_a_terminal(csv_file, tmp_path):
    """stderr on a (sized) pseudo-terminal: tqdm's bar with the stage names; stdout keeps the table."""
    import fcntl
    import pty
    import struct
    import termios

    m, s = pty.openpty()
    fcntl.ioctl(s, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    out = tmp_path / "stdout.txt"
    with open(out, "w") as fo:
        p = subprocess.Popen([str(BIN), "analyze", str(csv_file), "--channels", "gx"], stdout=fo, stderr=s)
    os.close(s)
    err = b""
    while True:
        try:
            d = os.read(m, 4096)
        except OSError:
            break
        if not d:
            break
        err += d
    assert p.wait(timeout=120) == 0
    text = err.decode(errors="replace")
    assert "analyze:" in text and "%|" in text and "fitting the noise model" in text
    assert "deg/sqrt(h)" in out.read_text() and "%|" not in out.read_text()


def test_memory_limit_chooses_the_path_and_a_bad_size_is_one_line(csv_file, tmp_path):
    """--memory-limit (issue #23): under the in-memory path's need the CSV is read in blocks, to
    the same numbers; the document says which path ran; a size that is none is refused in one line."""
    docs = {}
    for limit in ("64G", "1M"):
        j = tmp_path / f"{limit}.json"
        r = run(csv_file, "--json", j, "-q", "--memory-limit", limit)
        assert r.returncode == 0, r.stderr
        docs[limit] = json.loads(j.read_text())
    assert docs["64G"]["engine"]["path"] == "in_memory" and docs["1M"]["engine"]["path"] == "chunked"
    assert docs["1M"]["engine"]["memory_limit_bytes"] == 2**20
    assert docs["1M"]["checks"] == docs["64G"]["checks"]
    for c, ch in docs["64G"]["channels"].items():
        got = docs["1M"]["channels"][c]
        assert got["n"] == ch["n"] and got["edf"] == pytest.approx(ch["edf"], rel=1e-12)
        assert got["adev"] == pytest.approx(ch["adev"], rel=1e-12)
    # IMUNOISE_MEMORY_LIMIT is the command's default too (the flag wins)
    env = {k: v for k, v in os.environ.items() if not k.startswith("IMUNOISE_")}
    j = tmp_path / "env.json"
    r = subprocess.run([str(BIN), "analyze", str(csv_file), "--json", str(j), "-q"], capture_output=True, text=True,
                       env={**env, "IMUNOISE_MEMORY_LIMIT": "1M"}, timeout=300)
    assert r.returncode == 0, r.stderr
    assert json.loads(j.read_text())["engine"]["path"] == "chunked"
    r = subprocess.run([str(BIN), "analyze", str(csv_file), "--json", str(j), "-q", "--memory-limit", "64G"],
                       capture_output=True, text=True, env={**env, "IMUNOISE_MEMORY_LIMIT": "1M"}, timeout=300)
    assert r.returncode == 0 and json.loads(j.read_text())["engine"]["path"] == "in_memory"
    r = run(csv_file, "--memory-limit", "lots")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "memory limit 'lots'" in r.stderr
    h = subprocess.run([str(BIN), "analyze", "--help"], capture_output=True, text=True, timeout=60).stdout
    assert "--memory-limit" in h and "half the" in " ".join(h.split())
