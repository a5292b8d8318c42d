"""analysis.io._parquet_meta: a flat file's footer parsed without pyarrow.

The oracle is pyarrow's own metadata of the same file: every attribute the reader uses, of every
row group and column, must be what ``pyarrow.parquet.ParquetFile`` says, on files written every
way pyarrow writes them (plain or compressed, dictionaries, v1 or v2 pages, with or without
statistics and nulls, key-value metadata). A file of imunoise's own is read without importing
pyarrow at all (a fresh interpreter tells), and gives the same recording as pyarrow's decoding.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from imunoise.analysis import io
from imunoise.analysis.io import _parquet_meta as pm
from imunoise.analysis.io import _parquet_plain as pp
from imunoise.analysis.types import Recording

N = 20_000


def _table(nulls=False):
    rng = np.random.default_rng(5)
    cols = {"t": pa.array(np.arange(N) / 100.0)}
    for c in ("gx", "gy", "gz", "ax", "ay", "az"):
        cols[c] = pa.array(rng.standard_normal(N))
    temp = 25 + rng.standard_normal(N) * 0.01
    cols["temp"] = pa.array(temp, mask=(np.arange(N) % 7 == 0) if nulls else None)
    cols["note"] = pa.array(["x"] * N)
    return pa.table(cols).replace_schema_metadata({"imunoise": json.dumps({"rate": 100.0}), "other": "y"})


WAYS = {
    "plain": dict(compression="none", use_dictionary=False),
    "snappy": dict(compression="snappy"),
    "zstd-v2": dict(compression="zstd", data_page_version="2.0"),
    "dictionary": dict(compression="none", use_dictionary=True),
    "no-statistics": dict(compression="none", use_dictionary=False, write_statistics=False),
    "nulls": dict(compression="none", use_dictionary=False),
    "required": dict(compression="none", use_dictionary=False),
}


@pytest.mark.parametrize("way", WAYS)
def test_the_footer_says_what_pyarrow_says(tmp_path, way):
    tab = _table(nulls=way == "nulls")
    if way == "required":
        tab = tab.cast(pa.schema([pa.field(f.name, f.type, nullable=False) for f in tab.schema],
                                 metadata=tab.schema.metadata))
    p = tmp_path / f"{way}.parquet"
    pq.write_table(tab, p, row_group_size=6_000, **WAYS[way])
    bad, meta, leaves = pp.parse_footer(p)
    assert bad is None
    ours, ref = pm.footer(p, meta, leaves), pq.ParquetFile(p)
    assert ours is not None
    assert ours.schema_arrow.names == ref.schema_arrow.names
    assert ours.schema_arrow.metadata == ref.schema_arrow.metadata  # ARROW:schema kept out by both
    md, rmd = ours.metadata, ref.metadata
    assert (md.num_row_groups, md.num_columns) == (rmd.num_row_groups, rmd.num_columns) == (4, 9)
    for i in range(md.num_columns):
        a, b = md.schema.column(i), rmd.schema.column(i)
        assert (a.name, a.path, a.max_definition_level, a.max_repetition_level) == \
               (b.name, b.path, b.max_definition_level, b.max_repetition_level)
    for g in range(md.num_row_groups):
        assert md.row_group(g).num_rows == rmd.row_group(g).num_rows
        for i in range(md.num_columns):
            a, b = md.row_group(g).column(i), rmd.row_group(g).column(i)
            for k in ("physical_type", "compression", "has_dictionary_page", "num_values",
                      "total_compressed_size", "total_uncompressed_size", "data_page_offset"):
                assert getattr(a, k) == getattr(b, k), (g, i, k)
            assert set(a.encodings) == set(b.encodings)
            assert (a.file_path or None) == (b.file_path or None)
            assert (a.statistics is None) == (b.statistics is None)
            if b.statistics is not None:
                assert a.statistics.has_null_count == b.statistics.has_null_count
                if b.statistics.has_null_count:
                    assert a.statistics.null_count == b.statistics.null_count
            for mdef in (0, 1):  # so the direct reader takes the same chunks either way
                assert pp.chunk_ok(a, mdef, 0) == pp.chunk_ok(b, mdef, 0)


def test_a_nested_schema_is_left_to_pyarrow(tmp_path):
    rng = np.random.default_rng(1)
    tab = pa.table({"t": pa.array(np.arange(1000) / 100.0),
                    **{c: pa.array(rng.standard_normal(1000)) for c in ("gx", "gy", "gz", "ax", "ay", "az")},
                    "extra": pa.array([{"a": 1.0, "b": 2}] * 1000)})
    p = tmp_path / "nested.parquet"
    pq.write_table(tab, p, compression="none", use_dictionary=False)
    bad, meta, leaves = pp.parse_footer(p)
    assert bad is None and pm.footer(p, meta, leaves) is None
    rec = io.read(p)  # through pyarrow, as before
    assert np.array_equal(rec.data[:, 0], tab.column("gx").to_numpy())
    assert rec.meta["ignored_columns"] == ["extra"]


def test_our_own_files_are_read_without_importing_pyarrow(tmp_path):
    """A fresh interpreter: io.read of what io.write makes leaves pyarrow unimported; the same
    file's samples through pyarrow's decoder (the direct path switched off) are the same bits."""
    rng = np.random.default_rng(2)
    rec = Recording(np.arange(30_000) / 200.0, rng.standard_normal((30_000, 6)),
                    temp=np.linspace(20, 21, 30_000), source="sim")
    p = tmp_path / "own.parquet"
    io.write(rec, p, row_group_size=8192)
    code = ("import sys, json; from imunoise.analysis import io; r = io.read(sys.argv[1]); "
            "print(json.dumps({'arrow': 'pyarrow' in sys.modules, 'n': len(r), 'meta': r.meta.get('file_meta')}))")
    out = json.loads(subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True,
                                    check=True).stdout)
    assert out["arrow"] is False and out["n"] == 30_000
    direct = io.read(p)
    real = pp.read_chunk
    try:
        pp.read_chunk = lambda *a: False  # every chunk through pyarrow, opened when first needed
        decoded = io.read(p)
    finally:
        pp.read_chunk = real
    assert out["meta"] == direct.meta["file_meta"] == decoded.meta["file_meta"]
    assert np.array_equal(direct.t, decoded.t) and np.array_equal(direct.data, decoded.data)
    assert np.array_equal(direct.temp, decoded.temp) and np.array_equal(direct.data, rec.data)


@pytest.mark.parametrize("field", ["num_rows", "codec", "encodings", "version", "file_num_rows", "file_offset",
                                   "path_in_schema", "total_byte_size", "key"])
def test_a_footer_missing_a_field_is_left_to_pyarrow(field):
    """Built from a parsed footer with one field the format requires removed or of another type:
    None (pyarrow then reads the file, and refuses it in its words), not a guess."""
    leaves = [(5, 1, 0)]
    chunk = {2: 4, 3: {1: 5, 2: [0, 3], 3: [b"gx"], 4: 0, 5: 10, 6: 80, 7: 80, 9: 4}}
    meta = {1: 2, 2: [{4: b"schema", 5: 1}, {1: 5, 3: 1, 4: b"gx"}], 3: 10, 4: [{1: [chunk], 2: 80, 3: 10}],
            5: [{1: b"imunoise", 2: b"{}"}]}
    assert pm.footer("x", meta, leaves) is not None
    if field == "num_rows":
        meta[4][0][3] = b"10"
    elif field == "codec":
        del chunk[3][4]
    elif field == "encodings":
        chunk[3][2] = None
    elif field == "version":
        del meta[1]
    elif field == "file_num_rows":
        del meta[3]
    elif field == "file_offset":
        del chunk[2]
    elif field == "path_in_schema":
        chunk[3][3] = [b"gy"]
    elif field == "total_byte_size":
        del meta[4][0][2]
    else:
        del meta[5][0][1]
    assert pm.footer("x", meta, leaves) is None


def test_a_key_given_twice_keeps_its_first_value_as_pyarrow_does():
    meta = {1: 2, 2: [{4: b"schema", 5: 0}], 3: 0, 4: [],
            5: [{1: b"imunoise", 2: b"1"}, {1: b"imunoise", 2: b"2"}, {1: b"ARROW:schema", 2: b"x"}]}
    assert pm.footer("x", meta, []).schema_arrow.metadata == {b"imunoise": b"1"}


def test_a_column_name_that_is_not_utf8_is_an_input_error(tmp_path):
    """Left to pyarrow, whose UnicodeDecodeError becomes the reader's InputError (no traceback)."""
    from imunoise.analysis.errors import InputError

    p = tmp_path / "name.parquet"
    pq.write_table(pa.table({"t": np.arange(10.0), "gXx": np.zeros(10), "gy": np.zeros(10)}), p,
                   compression="none", use_dictionary=False, store_schema=False)
    raw = p.read_bytes()
    foot = len(raw) - 8 - int.from_bytes(raw[-8:-4], "little")
    p.write_bytes(raw[:foot] + raw[foot:].replace(b"gXx", b"g\xffx"))
    with pytest.raises(InputError) as e:
        io.read(p)
    assert "unreadable Parquet file" in str(e.value)


def test_a_file_replaced_while_it_is_read_is_an_input_error(tmp_path, monkeypatch):
    """The footer from one file, a chunk to decode opened from its replacement: refused, not mixed."""
    import os

    from imunoise.analysis.errors import InputError

    def make(path, value):
        n = 4000
        temp = pa.array(np.full(n, 20.0 + value), mask=np.arange(n) == 3000)  # a null: row group 1 decoded
        tab = pa.table({"t": np.arange(n) / 100.0, **{c: np.full(n, value) for c in ("gx", "gy", "gz")},
                        "temp": temp})
        pq.write_table(tab, path, compression="none", use_dictionary=False, row_group_size=2000)

    live, new = tmp_path / "live.parquet", tmp_path / "new.parquet"
    make(live, 1.0)
    make(new, 2.0)
    real, calls = pp.read_chunk, []

    def replace_at_first(*a):
        if not calls:
            os.replace(new, live)
        calls.append(1)
        return real(*a)

    monkeypatch.setattr(pp, "read_chunk", replace_at_first)
    with pytest.raises(InputError) as e:
        io.read(live)
    assert "changed while it was read" in str(e.value)
    monkeypatch.setattr(pp, "read_chunk", real)
    assert np.all(io.read(live).data == 2.0)  # read again once it is complete
