"""A flat Parquet file's footer as :mod:`imunoise.analysis.io.parquet` reads it, without pyarrow.

Why our own: ``import pyarrow.parquet`` takes 35-70 ms of a fresh process (measured on the 12 h,
200 Hz bench file: an ``imunoise analyze`` with it imported beforehand ends 35 ms sooner), and a
file that :func:`imunoise.analysis.io.write` or acquisition made needs nothing of it: its float
columns are plain, uncompressed doubles that :mod:`imunoise.analysis.io._parquet_plain` copies from
the file itself, and the footer is already parsed here (with the Thrift compact protocol) to
find what would make pyarrow's accessors abort. :class:`Footer` offers the part of
``pyarrow.parquet.ParquetFile`` the reader uses (``metadata.row_group(g).column(i)`` and their
attributes, ``schema.column(i)``, ``schema_arrow.names`` and ``.metadata``), and
``read_row_group`` opens the file with pyarrow the first time a chunk needs decoding, so a file
with any other chunk (compressed, dictionary-encoded, integers) reads as before.

Only a flat schema (every column a top-level leaf) with every field the format requires present
and of its Thrift type (and each chunk's path that of its column) is taken; anything else gives
None, and the reader opens the file with pyarrow as it always did, so a footer pyarrow refuses is
refused with pyarrow's words either way. Field numbers from the Apache Parquet format specification (parquet.thrift:
FileMetaData, SchemaElement, RowGroup, ColumnChunk, ColumnMetaData, Statistics, KeyValue).
"""

from __future__ import annotations

# parquet.thrift enums, by value, as pyarrow names them
TYPES = ("BOOLEAN", "INT32", "INT64", "INT96", "FLOAT", "DOUBLE", "BYTE_ARRAY", "FIXED_LEN_BYTE_ARRAY")
CODECS = ("UNCOMPRESSED", "SNAPPY", "GZIP", "LZO", "BROTLI", "LZ4", "ZSTD", "LZ4_RAW")
ENCODINGS = {0: "PLAIN", 2: "PLAIN_DICTIONARY", 3: "RLE", 4: "BIT_PACKED", 5: "DELTA_BINARY_PACKED",
             6: "DELTA_LENGTH_BYTE_ARRAY", 7: "DELTA_BYTE_ARRAY", 8: "RLE_DICTIONARY", 9: "BYTE_STREAM_SPLIT"}


class _Unusable(Exception):
    """A footer field missing or of the wrong type: pyarrow reads this file."""


def _int(d: dict, fid: int, default=None) -> int:
    v = d.get(fid, default)
    if isinstance(v, bool) or not isinstance(v, int):
        raise _Unusable(fid)
    return v


class Statistics:
    """``ColumnChunkMetaData.statistics``: only the null count is used."""

    def __init__(self, st: dict):
        self.has_null_count = isinstance(st.get(3), int)
        self.null_count = st.get(3) if self.has_null_count else None


class ColumnChunk:
    """One column chunk's metadata, with pyarrow's attribute names (ColumnChunkMetaData)."""

    def __init__(self, cc: dict, name: bytes):
        md = cc.get(3)
        if not isinstance(md, dict):
            raise _Unusable("meta_data")
        _int(cc, 2)  # file_offset: required by the format (pyarrow refuses a footer without it)
        if md.get(3) != [name]:  # path_in_schema: this top-level column's
            raise _Unusable("path_in_schema")
        ptype, codec = _int(md, 1), _int(md, 4)
        if not 0 <= ptype < len(TYPES) or not 0 <= codec < len(CODECS):
            raise _Unusable("type")
        self.physical_type, self.compression = TYPES[ptype], CODECS[codec]
        enc = md.get(2)
        if not isinstance(enc, list) or not all(isinstance(e, int) for e in enc):
            raise _Unusable("encodings")
        self.encodings = tuple(ENCODINGS.get(e, f"UNKNOWN_{e}") for e in enc)
        fp = cc.get(1)
        self.file_path = fp.decode("utf-8", "replace") if isinstance(fp, bytes) and fp else None
        self.num_values = _int(md, 5)
        self.total_uncompressed_size = _int(md, 6)
        self.total_compressed_size = _int(md, 7)
        self.data_page_offset = _int(md, 9)
        self.has_dictionary_page = md.get(11) is not None
        st = md.get(12)
        self.statistics = Statistics(st) if isinstance(st, dict) else None


class RowGroup:
    """``RowGroupMetaData``: ``num_rows`` and ``column(i)``."""

    def __init__(self, rg: dict, names: list):
        self.num_rows = _int(rg, 3)
        _int(rg, 2)  # total_byte_size: required
        cols = rg.get(1)
        if self.num_rows < 0 or not isinstance(cols, list) or len(cols) != len(names):
            raise _Unusable("row group")
        self._cols = [ColumnChunk(c, nm) if isinstance(c, dict) else None for c, nm in zip(cols, names)]
        if None in self._cols:
            raise _Unusable("column chunk")

    def column(self, i: int) -> ColumnChunk:
        return self._cols[i]


class SchemaColumn:
    """``ColumnSchema`` of a top-level leaf: its name is its path."""

    def __init__(self, name: str, max_def: int, max_rep: int):
        self.name = self.path = name
        self.max_definition_level, self.max_repetition_level = max_def, max_rep


class _Schema:
    def __init__(self, columns):
        self._columns = columns
        self.names = [c.name for c in columns]

    def column(self, i: int) -> SchemaColumn:
        return self._columns[i]


class _ArrowSchema:
    """``schema_arrow``: the columns' names and the file's key-value metadata."""

    def __init__(self, names, kv):
        self.names, self.metadata = names, kv or None


class Footer:
    """The footer of ``path`` as the reader uses a ``pyarrow.parquet.ParquetFile``; see the module."""

    def __init__(self, path, meta: dict, leaves: list):
        self.path = path
        schema = meta.get(2)
        root = schema[0] if isinstance(schema, list) and schema and isinstance(schema[0], dict) else None
        if root is None or len(schema) != len(leaves) + 1 or _int(root, 5, 0) != len(leaves):
            raise _Unusable("a nested schema")  # every element after the root is a leaf of it
        _int(meta, 1)  # version: required (pyarrow refuses a footer without it), as num_rows is
        self.num_rows = _int(meta, 3)
        cols, raw = [], []
        for el, (_, max_def, max_rep) in zip(schema[1:], leaves):
            name = el.get(4)
            if not isinstance(name, bytes) or el.get(5):
                raise _Unusable("schema element")
            try:
                cols.append(SchemaColumn(name.decode("utf-8"), max_def, max_rep))
            except UnicodeDecodeError:
                raise _Unusable("name") from None
            raw.append(name)
        self.schema = _Schema(cols)
        groups = meta.get(4) or []
        if not isinstance(groups, list) or not all(isinstance(g, dict) for g in groups):
            raise _Unusable("row groups")
        self._groups = [RowGroup(g, raw) for g in groups]
        kv = {}
        for item in meta.get(5) or []:
            if not isinstance(item, dict) or not isinstance(item.get(1), bytes):
                raise _Unusable("key_value_metadata")  # a KeyValue without its key
            if item[1] != b"ARROW:schema":  # pyarrow keeps it out of schema_arrow.metadata too
                v = item.get(2)
                kv.setdefault(item[1], v if isinstance(v, bytes) else b"")  # a key twice: the first, as pyarrow
        self.schema_arrow = _ArrowSchema(self.schema.names, kv)
        self._arrow = None
        self.ident = None  # the reader's identity of the file (analysis.io.parquet._identity)

    # ParquetFile.metadata is the file's FileMetaData; here the footer is both
    @property
    def metadata(self) -> "Footer":
        return self

    @property
    def num_row_groups(self) -> int:
        return len(self._groups)

    @property
    def num_columns(self) -> int:
        return len(self.schema.names)

    def row_group(self, g: int) -> RowGroup:
        return self._groups[g]

    def arrow(self):
        """The file opened by pyarrow (the first time a chunk is not one read directly)."""
        if self._arrow is None:
            import pyarrow.parquet as pq

            self._arrow = pq.ParquetFile(self.path, memory_map=True)
        return self._arrow

    def read_row_group(self, g: int, columns=None, use_threads: bool = True):
        return self.arrow().read_row_group(g, columns=columns, use_threads=use_threads)


def footer(path, meta: dict, leaves: list) -> Footer | None:
    """``Footer`` of a parsed FileMetaData (``meta``, as :func:`_parquet_plain.parse_footer` gives
    it, with its leaves), or None where this file is left to pyarrow (nested, or a field missing)."""
    try:
        return Footer(path, meta, leaves)
    except (_Unusable, TypeError, ValueError, AttributeError, IndexError, KeyError):
        return None
