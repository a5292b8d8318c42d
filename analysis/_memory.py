"""Large uninitialised arrays that are cheap to fill the first time.

numpy asks the kernel for transparent huge pages on large allocations; where the kernel then
compacts memory on the first touch (``defrag=madvise``, common on VMs) writing a fresh 345 MB
array was measured at 0.2 to 1 s, against 0.17 s for a ``MAP_POPULATE`` anonymous mapping (the
kernel zeroes the pages in bulk), with the same speed afterwards. Used for the phase arrays of
the deviation engine and the sample arrays the readers fill.
"""

from __future__ import annotations

import mmap
import weakref

import numpy as np

POPULATE_BYTES = 1 << 26  # arrays from 64 MiB up are mapped and pre-faulted in one go


def empty(shape, dtype=np.float64, order: str = "C") -> np.ndarray:
    """Like ``np.empty``; arrays of ``POPULATE_BYTES`` and more are a pre-faulted anonymous mapping.

    Falls back to ``np.empty`` where ``MAP_POPULATE`` does not exist (not Linux) or the mapping
    fails. The returned array keeps its mapping alive.
    """
    shape = (shape,) if np.isscalar(shape) else tuple(shape)
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape)) * dtype.itemsize
    flags = getattr(mmap, "MAP_POPULATE", 0)
    if nbytes < POPULATE_BYTES or not flags:
        return np.empty(shape, dtype=dtype, order=order)
    try:
        buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | flags)
    except (OSError, ValueError, AttributeError):
        return np.empty(shape, dtype=dtype, order=order)
    _OURS.add(buf)
    return np.frombuffer(buf, dtype=dtype).reshape(shape, order=order)


_OURS = weakref.WeakSet()  # the anonymous mappings made here: the only ones discard() touches
MADV_DONTNEED = 4


def mapping_of(a) -> "mmap.mmap | None":
    """The ``mmap`` behind array ``a`` (a view of one made here, of an ``np.memmap``, or of
    ``np.frombuffer`` over a mapping), or None."""
    while a is not None and not isinstance(a, mmap.mmap):
        if isinstance(a, memoryview):  # np.frombuffer's array views the mapping through one
            a = a.obj
        else:
            a = getattr(a, "_mmap", None) or getattr(a, "base", None)  # np.memmap keeps its own
    return a


def _root(a):
    """The mapping made here that array ``a`` views, with its address and size; None if none."""
    buf = mapping_of(a)
    if buf is None or buf not in _OURS or buf.closed:
        return None
    return buf, np.frombuffer(buf, dtype=np.uint8).__array_interface__["data"][0], len(buf)


def discard(*arrays):
    """Give the pages of the mappings made here (:func:`empty`, :class:`Deferred`) under
    ``arrays`` back to the kernel, on a helper thread, which is returned (None if there was
    nothing to give back). The arrays must not be read again: they then read as zeros. Arrays
    in no such mapping (None, plain numpy arrays, memory maps of files) are left as they are.

    Why: the kernel takes 0.05 s (one core) to free the 550 MB of a 12 h, 200 Hz, 6-channel
    recording, which it otherwise does at the process's exit, after all the rest; here it does
    so beside the fits, which use one core (``imunoise analyze`` of the bench file 0.04 s sooner,
    median of 16 alternating pairs).
    """
    fn = _madvise()
    spans, seen = [], set()
    for a in arrays:
        r = _root(a) if fn is not None else None
        if r is not None and id(r[0]) not in seen:
            seen.add(id(r[0]))
            spans.append(r)  # the mapping is held until its pages are given back
    if not spans:
        return None
    import threading

    def run():
        for _buf, addr, size in spans:
            fn(addr, size, MADV_DONTNEED)

    th = threading.Thread(target=run, name="imunoise-discard", daemon=True)
    th.start()
    return th


MADV_POPULATE_WRITE = 23  # Linux 5.14+: fault the pages of a range in, writable (madvise(2))
_libc = None


def _madvise():
    """libc's ``madvise`` through ctypes (which releases the GIL; ``mmap.madvise`` does not), or None."""
    global _libc
    if _libc is None:
        try:
            import ctypes
            import ctypes.util

            lib = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
            fn = lib.madvise
            fn.argtypes = (ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int)
            fn.restype = ctypes.c_int
            _libc = fn
        except (OSError, AttributeError):
            _libc = False
    return _libc or None


class Deferred:
    """An array like :func:`empty` gives, whose pages are faulted in by :meth:`populate`, range
    by range, instead of all at once when it is mapped.

    Why: a reader copying a file into the array waits for the kernel to zero each page first
    (0.13 s for the 484 MB of a 12 h, 200 Hz, 6-channel recording on the benchmark machine,
    about as long as the copy itself). A helper thread populating the ranges from the last one
    the reader fills back does the zeroing on the other core while the reader copies from the
    first (:class:`imunoise.analysis.io.parquet._Populate`); the reader's copy faults the pages
    the helper has not reached, as it would without. Falls back to a
    pre-faulted (or plain) array where ``MADV_POPULATE_WRITE`` is not there: then
    :meth:`populate` does nothing.
    """

    def __init__(self, shape, dtype=np.float64):
        shape = (shape,) if np.isscalar(shape) else tuple(shape)
        dtype = np.dtype(dtype)
        nbytes = int(np.prod(shape)) * dtype.itemsize
        self._fn = _madvise() if nbytes >= POPULATE_BYTES else None
        self._addr = None
        if self._fn is not None:
            try:
                buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
                _OURS.add(buf)
                self.array = np.frombuffer(buf, dtype=dtype).reshape(shape)
                addr = self.array.__array_interface__["data"][0]
                if self._fn(addr, mmap.PAGESIZE, MADV_POPULATE_WRITE) == 0:  # the kernel has it
                    self._addr, self._nbytes = addr, nbytes
                    return
            except (OSError, ValueError):
                pass
        self.array = empty(shape, dtype)

    @property
    def deferred(self) -> bool:
        """True if the pages are left to :meth:`populate` (False: pre-faulted or a plain array)."""
        return self._addr is not None

    def populate(self, start: int, stop: int) -> bool:
        """Fault in the pages holding bytes ``start <= b < stop`` of the array; False if it could not."""
        if not self.deferred:
            return False
        pg = mmap.PAGESIZE
        a = max(0, start) // pg * pg
        b = min(self._nbytes, -(-stop // pg) * pg)
        return b <= a or self._fn(self._addr + a, b - a, MADV_POPULATE_WRITE) == 0
