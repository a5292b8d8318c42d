"""Plain, uncompressed float64 Parquet column chunks copied straight into a NumPy buffer.

Why our own (pyarrow reads everything else): a column chunk that ``imunoise.analysis.io.write`` makes
(PLAIN encoding, no compression, no nulls) is, page by page, a short Thrift header, the
definition levels (all 1) and the raw little-endian doubles. pyarrow decodes it into a freshly
allocated Arrow buffer (the kernel zeroes those pages first), decodes the levels, and the
reader then copies that buffer into its own array: for the 12 h, 200 Hz, 6-channel bench file
(484 MB) 0.2 to 0.4 s of a 1.4 s analysis. Here the page headers are parsed from a memory map
and the doubles go from the file into the destination with one ``preadv`` per chunk (the kernel
copies from the page cache), and nothing else of their size is allocated.

Only what is certain is taken: physical type DOUBLE, codec UNCOMPRESSED, PLAIN values, no
dictionary page, no repetition, no nulls (the column is required, or every page's definition
levels say all values are present; a chunk whose statistics count nulls is not tried), data
pages v1 with RLE levels or v2 uncompressed, in the file itself. Every page header is checked
(type, sizes within the chunk, value count, encoding) and the values must add up to the row
group's rows; anything else returns False before the destination is touched or, if found midway, after it
was partly written (the caller then reads the chunk with pyarrow, which overwrites it).

Page layout from the Apache Parquet format specification (parquet.thrift: PageHeader,
DataPageHeader, DataPageHeaderV2; Encodings.md: PLAIN, RLE levels with a 4-byte length prefix
in v1 pages) and the Thrift compact protocol specification (Apache Thrift,
doc/specs/thrift-compact-protocol.md).
"""

from __future__ import annotations

import os
import struct
import sys

import numpy as np

# parquet.thrift enums
DATA_PAGE, INDEX_PAGE, DICTIONARY_PAGE, DATA_PAGE_V2 = 0, 1, 2, 3
PLAIN, RLE = 0, 3

# Thrift compact protocol element types
_STOP, _TRUE, _FALSE, _BYTE, _I16, _I32, _I64, _DOUBLE, _BINARY, _LIST, _SET, _MAP, _STRUCT = range(13)


class _Bad(Exception):
    """Not a page we read ourselves (or not a well-formed one)."""


class _Reader:
    """Thrift compact protocol, just what a PageHeader needs: ints, bools, structs; the rest skipped."""

    MAX_DEPTH = 16  # a PageHeader nests 3 deep; garbage that nests deeper is not a header

    def __init__(self, buf: bytes):
        self.b, self.i, self.depth = buf, 0, 0

    def _enter(self):
        self.depth += 1
        if self.depth > self.MAX_DEPTH:
            raise _Bad("structures nested too deep")

    def byte(self) -> int:
        if self.i >= len(self.b):
            raise _Bad("header runs past the bytes read")
        v = self.b[self.i]
        self.i += 1
        return v

    def varint(self) -> int:
        shift = out = 0
        while True:
            c = self.byte()
            out |= (c & 0x7F) << shift
            if not c & 0x80:
                return out
            shift += 7
            if shift > 63:
                raise _Bad("varint too long")

    def zigzag(self) -> int:
        v = self.varint()
        return (v >> 1) ^ -(v & 1)

    def skip(self, t: int, element: bool = False) -> None:
        """Skip a value of type ``t``; ``element``: inside a list, set or map, where a bool is a
        byte of its own (in a struct it lives in the field header)."""
        if t in (_TRUE, _FALSE):
            if element:
                self.byte()
            return
        if t == _BYTE:
            self.byte()
        elif t in (_I16, _I32, _I64):
            self.varint()
        elif t == _DOUBLE:
            self.i += 8
        elif t == _BINARY:
            size = self.varint()  # (not `self.i += self.varint()`: that adds to the old i)
            self.i += size
        elif t in (_LIST, _SET):
            h = self.byte()
            size, et = h >> 4, h & 0x0F
            if size == 15:
                size = self.varint()
            if size > len(self.b) - self.i:  # every element takes at least a byte
                raise _Bad("list longer than the header")
            self._enter()
            for _ in range(size):
                self.skip(et, element=True)
            self.depth -= 1
        elif t == _MAP:
            size = self.varint()
            if size > len(self.b) - self.i:
                raise _Bad("map longer than the header")
            if size:
                kv = self.byte()
                self._enter()
                for _ in range(size):
                    self.skip(kv >> 4, element=True)
                    self.skip(kv & 0x0F, element=True)
                self.depth -= 1
        elif t == _STRUCT:
            self.struct(want=())
        else:
            raise _Bad(f"unknown Thrift type {t}")
        if self.i > len(self.b):
            raise _Bad("header runs past the bytes read")

    def fields(self):
        """``(field id, type)`` of each field of the struct at the reader, up to its STOP; the
        caller reads or skips each field's value before taking the next."""
        self._enter()
        last = 0
        while True:
            h = self.byte()
            t = h & 0x0F
            if t == _STOP:
                self.depth -= 1
                return
            delta = h >> 4
            fid = last + delta if delta else self.zigzag()
            last = fid
            yield fid, t

    def struct(self, want=None) -> dict:
        """Fields as {id: value}: ints and bools kept, structs kept if their id is in ``want``."""
        out = {}
        for fid, t in self.fields():
            if t in (_TRUE, _FALSE):
                out[fid] = t == _TRUE
            elif t in (_I16, _I32, _I64):
                out[fid] = self.zigzag()
            elif t == _BYTE:
                out[fid] = self.byte()
            elif t == _STRUCT and want is not None and fid in want:
                out[fid] = self.struct(want=())
            else:
                self.skip(t)
        return out


def _header(src, pos: int) -> tuple[dict, int]:
    """The PageHeader at ``pos`` of ``src`` (the file, memory-mapped): ({field: value}, its length)."""
    for size in (256, 4096, 1 << 16, 1 << 20):
        buf = src[pos:pos + size]
        r = _Reader(buf)
        try:
            # PageHeader: 1 type, 2 uncompressed_page_size, 3 compressed_page_size, 4 crc,
            # 5 data_page_header, 7 dictionary_page_header, 8 data_page_header_v2
            h = r.struct(want=(5, 8))
            return h, r.i
        except _Bad:
            if len(buf) < size:  # the file ended: a real error, not a short read
                raise
    raise _Bad("page header over 1 MiB")


def chunk_ok(col, max_def: int, max_rep: int) -> bool:
    """Whether a column chunk (pyarrow ColumnChunkMetaData) is one this module reads."""
    if col.physical_type != "DOUBLE" or col.compression not in ("UNCOMPRESSED", "NONE") or max_rep != 0 \
            or max_def > 1 or col.has_dictionary_page or not set(col.encodings) <= {"PLAIN", "RLE", "BIT_PACKED"}:
        return False
    if col.file_path:  # the chunk lives in another file
        return False
    st = col.statistics  # nulls are found page by page (levels); a chunk that says it has some is not tried
    if max_def == 1 and st is not None and st.has_null_count and st.null_count != 0:
        return False
    return True


def _all_present(levels: bytes, nv: int) -> bool:
    """Whether RLE/bit-packed definition levels of bit width 1 say all ``nv`` values are present.

    The hybrid encoding (Encodings.md, "Run Length Encoding / Bit-Packing Hybrid"): runs, each
    a varint header; an even header is a repeated value (header >> 1 times, one byte holding
    it), an odd one (header >> 1) groups of 8 bit-packed values, one byte per group at width 1.
    """
    r, seen, L = _Reader(levels), 0, len(levels)
    try:
        while seen < nv:
            h = r.varint()  # the run header: the same ULEB128 varint as Thrift's
            if h >> 42:  # more than six bytes of it: not a run header of levels
                return False
            i = r.i
            if h & 1:  # bit-packed: (h >> 1) * 8 values
                groups = h >> 1
                if groups == 0 or i + groups > L:
                    return False
                take = min(8 * groups, nv - seen)
                full, rest = divmod(take, 8)
                if levels[i:i + full].count(0xFF) != full:
                    return False
                if rest and (levels[i + full] & ((1 << rest) - 1)) != (1 << rest) - 1:
                    return False
                r.i = i + groups
                seen += take
            else:
                count = h >> 1
                if count == 0 or i >= L or levels[i] != 1:
                    return False
                r.i = i + 1
                seen += count
    except (_Bad, IndexError):
        return False
    return True


def _pages(src, col, max_def: int, n: int) -> list[tuple[int, int]] | None:
    """``[(file offset of the values, number of values), ...]`` of a chunk's pages, or None."""
    pos, end = col.data_page_offset, col.data_page_offset + col.total_compressed_size
    out, q = [], 0
    while pos < end:
        h, hlen = _header(src, pos)
        ptype, usize, csize = h.get(1), h.get(2), h.get(3)
        if csize is None or usize is None or csize < 0 or csize != usize:
            return None  # sizes missing, or a compressed page
        body = pos + hlen
        if csize >= 1 << 31 or body + csize > end or end > len(src):
            return None  # a page (i32 sizes) past its chunk or the file
        if ptype == DATA_PAGE:
            d = h.get(5)
            if not d or d.get(2) != PLAIN:
                return None
            nv, skip = d.get(1, -1), 0
            if max_def == 1:  # RLE levels behind a 4-byte length
                if d.get(3) != RLE or body + 4 > end:
                    return None
                nlev = struct.unpack("<i", src[body:body + 4])[0]
                if nlev < 0 or body + 4 + nlev > end or not _all_present(src[body + 4:body + 4 + nlev], nv):
                    return None
                skip = 4 + nlev
        elif ptype == DATA_PAGE_V2:
            d = h.get(8)
            # DataPageHeaderV2: 1 num_values, 2 num_nulls, 3 num_rows, 4 encoding,
            # 5 definition_levels_byte_length, 6 repetition_levels_byte_length, 7 is_compressed
            # (is_compressed is moot: the chunk's codec is UNCOMPRESSED and csize == usize)
            if not d or d.get(4) != PLAIN or d.get(2, -1) != 0 or d.get(6, 0) != 0:
                return None
            nv, skip = d.get(1, -1), d.get(5, 0)
            if max_def == 1 and (skip < 0 or body + skip > end or not _all_present(src[body:body + skip], nv)):
                return None
        elif ptype == INDEX_PAGE:
            pos = body + csize
            continue
        else:
            return None  # a dictionary page, or something unknown
        if nv < 0 or q + nv > n or skip < 0 or csize - skip != 8 * nv:
            return None
        out.append((body + skip, nv))
        q += nv
        pos = body + csize
    return out if (q == n and pos == end) else None


def read_chunk(src, fd: int, col, max_def: int, dest: np.ndarray) -> bool:
    """Copy a column chunk's doubles into ``dest`` (contiguous float64, one slot per row).

    ``src`` is the file memory-mapped (the page headers are parsed from it), ``fd`` its
    descriptor (the values are read with ``os.preadv``: one system call, one release of the GIL,
    for the whole chunk, its headers read into a scratch buffer), ``col`` the chunk's metadata
    (see :func:`chunk_ok`, which the caller has checked). False, and ``dest`` maybe partly
    written, if a page is not as expected.
    """
    if dest.dtype != np.float64 or not dest.flags.c_contiguous or sys.byteorder != "little":
        return False  # (Parquet stores little-endian doubles; a big-endian host leaves it to pyarrow)
    try:
        pages = _pages(src, col, max_def, len(dest))
        if pages is None:
            return False
        view = memoryview(dest).cast("B")
        start = col.data_page_offset
        gaps = [off - (prev_off + 8 * prev_n) for (prev_off, prev_n), (off, _) in
                zip([(start, 0)] + pages[:-1], pages)]
        scratch = memoryview(bytearray(max(gaps + [1])))
        bufs, q = [], 0
        for gap, (_, nv) in zip(gaps, pages):
            if gap:
                bufs.append(scratch[:gap])
            bufs.append(view[8 * q:8 * (q + nv)])
            q += nv
        pos = start
        step = max(2, min(os.sysconf("SC_IOV_MAX") if hasattr(os, "sysconf") else 1024, 1024))
        for k in range(0, len(bufs), step):
            part = bufs[k:k + step]
            want = sum(len(b) for b in part)
            if os.preadv(fd, part, pos) != want:
                return False
            pos += want
    except (_Bad, OSError, struct.error, ValueError, OverflowError, MemoryError, RecursionError):
        return False
    return True


# ------------------------------------------------------------------ footer consistency -----
class _Full(_Reader):
    """The compact protocol with every value kept (lists as lists, binaries as bytes): enough to
    walk a FileMetaData footer."""

    MAX_DEPTH = 32

    def value(self, t: int, element: bool = False):
        if t in (_TRUE, _FALSE):
            return (self.byte() == 1) if element else t == _TRUE
        if t == _BYTE:
            return self.byte()
        if t in (_I16, _I32, _I64):
            return self.zigzag()
        if t == _DOUBLE:
            self.i += 8
            return None
        if t == _BINARY:
            size = self.varint()
            v = self.b[self.i:self.i + size]
            self.i += size
            if self.i > len(self.b):
                raise _Bad("binary runs past the footer")
            return v
        if t in (_LIST, _SET):
            h = self.byte()
            size, et = h >> 4, h & 0x0F
            if size == 15:
                size = self.varint()
            if size > len(self.b) - self.i:
                raise _Bad("list longer than the footer")
            self._enter()
            out = [self.value(et, element=True) for _ in range(size)]
            self.depth -= 1
            return out
        if t == _MAP:
            self.skip(t)
            return None
        if t == _STRUCT:
            return self.full_struct()
        raise _Bad(f"unknown Thrift type {t}")

    def full_struct(self) -> dict:
        return {fid: self.value(t) for fid, t in self.fields()}


def footer_problem(path) -> str | None:
    """What in a Parquet footer would make pyarrow's metadata accessors abort the process instead
    of raising (pyarrow 26 throws C++ exceptions through ``RowGroupMetaData.column`` and
    ``ColumnChunkMetaData.statistics`` that end in ``std::terminate``): a column chunk whose
    physical type is not its schema column's, a level histogram of the wrong length, a row group
    with another number of column chunks than the schema has columns. None when none is found
    (then pyarrow's own checks apply); the footer is parsed here with the compact protocol."""
    return parse_footer(path)[0]


def parse_footer(path) -> tuple[str | None, dict | None, list | None]:
    """``(problem, FileMetaData, leaves)`` of a Parquet file: the problem as :func:`footer_problem`
    words it (or None), the footer as ``{field id: value}`` and the schema's leaves as
    ``(physical type, max definition level, max repetition level)``; both None where the footer
    could not be parsed or its schema is not a list of structures (pyarrow then says why)."""
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            if size < 12:
                return None, None, None
            f.seek(size - 8)
            tail = f.read(8)
            if tail[4:] != b"PAR1":
                return None, None, None
            n = struct.unpack("<I", tail[:4])[0]
            if n + 12 > size:
                return None, None, None  # pyarrow says so itself
            f.seek(size - 8 - n)
            meta = _Full(f.read(n)).full_struct()
    except _Bad as e:
        return f"unreadable footer ({e})", None, None
    except (OSError, RecursionError) as e:
        return f"unreadable footer ({type(e).__name__})", None, None
    schema = meta.get(2)
    if not isinstance(schema, list) or not schema or not all(isinstance(s, dict) for s in schema):
        return None, None, None
    leaves = []  # (physical type, max definition level, max repetition level) per leaf, in order

    def walk(k: int, dl: int, rl: int) -> int:
        if k >= len(schema) or len(leaves) > 100_000:
            raise _Bad("schema tree does not match its children counts")
        el = schema[k]
        rep = el.get(3, 0)
        if rep not in (0, 1, 2):  # FieldRepetitionType: REQUIRED, OPTIONAL, REPEATED
            raise _Bad(f"schema element {k}: unknown repetition type {rep}")
        dl2, rl2 = dl + (rep != 0), rl + (rep == 2)
        kids = el.get(5)
        if not kids:
            if el.get(1) not in range(8):  # Type: BOOLEAN .. FIXED_LEN_BYTE_ARRAY
                raise _Bad(f"schema element {k}: unknown physical type {el.get(1)}")
            leaves.append((el.get(1), dl2, rl2))
            return k + 1
        k += 1
        for _ in range(int(kids)):
            k = walk(k, dl2, rl2)
        return k

    try:
        root = schema[0]
        k = 1
        for _ in range(int(root.get(5, 0) or 0)):
            k = walk(k, 0, 0)
    except _Bad as e:
        return str(e), None, None
    except (RecursionError, TypeError, ValueError):
        return "schema tree does not match its children counts", None, None
    try:
        for g, rg in enumerate(meta.get(4) or []):
            if not isinstance(rg, dict):
                return f"row group {g} is not a structure", None, None
            cols = rg.get(1) or []
            if len(cols) != len(leaves):
                return f"row group {g} has {len(cols)} column chunks, the schema {len(leaves)} columns", None, None
            for j, cc in enumerate(cols):
                md = cc.get(3) if isinstance(cc, dict) else None
                if not isinstance(md, dict):
                    continue
                ptype, max_def, max_rep = leaves[j]
                if md.get(1) != ptype:
                    return f"row group {g}, column {j}: chunk type {md.get(1)} but schema type {ptype}", None, None
                if md.get(4) not in range(8):  # CompressionCodec: UNCOMPRESSED .. LZ4_RAW
                    return f"row group {g}, column {j}: unknown compression codec {md.get(4)}", None, None
                ss = md.get(16)
                if isinstance(ss, dict):
                    for fid, top, what in ((2, max_rep, "repetition"), (3, max_def, "definition")):
                        h = ss.get(fid)
                        if isinstance(h, list) and h and len(h) != top + 1:
                            return f"row group {g}, column {j}: {what} level histogram of {len(h)} values, not {top + 1}", None, None
    except (TypeError, ValueError, AttributeError, KeyError, IndexError):  # fields of the wrong Thrift type
        return "row group or column chunk fields of the wrong type", None, None
    return None, meta, leaves
