"""analysis._memory.discard: the pages of a consumed recording are given back early, and nothing
reads them afterwards (the document of analyze_path, which discards, equals analyze's, which
does not)."""

import json

import numpy as np

from imunoise.analysis import _memory, io
from imunoise.analysis.pipeline import analyze, analyze_path
from imunoise.analysis.simulate import static_recording


def test_discard_gives_back_the_pages_of_mappings_made_here():
    a = _memory.empty(_memory.POPULATE_BYTES // 8 + 4096)
    assert _memory._root(a) is not None  # large enough to be a mapping of its own
    a[:] = 1.0
    th = _memory.discard(a[7:])  # a view finds its mapping
    assert th is not None
    th.join()
    assert not a.any()  # the pages were given back: they read as zeros now


def test_discard_leaves_every_other_array_alone(tmp_path):
    plain = np.ones(1000)
    small = _memory.empty(1000)  # under POPULATE_BYTES: a plain numpy array
    small[:] = 2.0
    f = tmp_path / "x.npy"
    np.save(f, np.arange(1 << 20, dtype=np.float64))
    mapped = np.load(f, mmap_mode="r")  # a memory map of a file, not one of ours
    assert _memory.discard(plain, small, mapped, None) is None
    assert (plain == 1.0).all() and (small == 2.0).all() and mapped[-1] == (1 << 20) - 1


def _without(doc, *keys):
    return json.dumps({k: v for k, v in doc.items() if k not in keys}, sort_keys=True)


def test_the_consumed_analysis_equals_the_one_of_a_kept_recording(tmp_path):
    # 1.5e6 rows x 6 channels: the reader's buffers are mappings of _memory, so analyze_path
    # overwrites them with the phase and discards them before the fits
    rec = static_recording(4.2 * 3600, 100.0, seed=5)
    p = tmp_path / "r.parquet"
    io.write(rec, p)
    back = io.read(p)
    assert _memory._root(back.data) is not None  # (the times, 12 MB, are a plain array)
    kept = analyze(back)
    consumed = analyze_path(p)
    assert consumed["engine"]["path"] == "in_memory"
    assert _without(consumed, "created", "engine") == _without(kept, "created", "engine")
    assert np.isfinite(back.data).all() and back.data.any()  # analyze kept what it was given
