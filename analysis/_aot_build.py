"""Build the numeric kernels ahead of time: ``python -m imunoise.analysis._aot_build`` (``make install`` runs it).

Compiles every kernel's ``aot`` argument types (see :mod:`imunoise.analysis._jit`) with ``numba.pycc``
into one extension module, ``analysis/_aot*.so``, for this machine's CPU (as numba's JIT
would), each variant releasing the GIL as ``nogil`` kernels do (the engine runs channels on
threads; no kernel touches a Python object). Writes ``analysis/_aot.json`` last: the index of
the variants (symbol, kernel, argument keys), the sha256 of the sources they came from and the
CPU's feature flags. Until the index is written nothing uses the new module; a failed build
leaves none, and the kernels run on numba's JIT as before.

Why numba.pycc and not a C extension of our own: the kernels stay one numba source, tested
against the JIT and the slow references, with no second implementation to keep in step.
``numba.pycc`` is pending deprecation upstream; where it is gone the build says so and the
JIT serves.
"""

from __future__ import annotations

import importlib
import json
import os
import sys
import tempfile
import time
import warnings

from imunoise.analysis import _jit

#: the modules whose kernels are built (all the ``@njit`` kernels of the package)
KERNEL_MODULES = (
    "imunoise.analysis.noise._kernels",
    "imunoise.analysis.deviation._nb_phase",
    "imunoise.analysis.deviation._nb_diff",
    "imunoise.analysis.deviation._nb_mdev",
    "imunoise.analysis.deviation.noise_id",
    "imunoise.analysis.deviation._nb_stream",
    "imunoise.analysis.noise._covkernel",
    "imunoise.analysis.noise._fitkernels",
    "imunoise.analysis.io._kernels",
)
#: what the compiled code depends on besides the kernel modules: constants numba freezes into
#: it (the covariance tables), the key scheme and this build
EXTRA_SOURCES = ("noise/covariance.py", "_jit.py", "_aot_build.py")


def _rel(modname: str) -> str:
    return modname.split(".", 2)[2].replace(".", "/") + ".py"


def sources() -> tuple:
    return tuple(_rel(m) for m in KERNEL_MODULES) + EXTRA_SOURCES


def parse_spec(spec: str, names: dict) -> tuple:
    """Argument types from an ``aot`` string: numba's notation (``"float64[::1], int64"``, as
    ``numba.core.sigutils`` evaluates it, in ``numba.types``), plus ``readonly(float64[:, :])``
    for a read-only array (a memory-mapped ``.npy`` file)."""
    return tuple(eval(f"({spec},)", {"__builtins__": {}}, names))  # noqa: S307 - our own source's strings


def _release_gil_flags(pc):
    """numba.pycc compiles every export with one ``Flags()``; ours release the GIL (``nogil``)."""
    base = pc.Flags

    class Flags(base):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            self.release_gil = True

    pc.Flags = Flags


def _per_kernel_fastmath(pc, fastmath: dict):
    """numba.pycc compiles every export with the same flags, so a kernel's own ``fastmath``
    (e.g. ``reassoc``, which lets LLVM vectorise a reduction: the lag-1 ACF sweep ran 1.4-2.4x
    slower without it) would be dropped; compile each export with the one its decorator
    declares, as numba's JIT does. (Kernels it calls are compiled with their own options in
    either case.)"""
    from numba.core.cpu import FastMathOptions

    base = pc.compile_extra

    def compile_extra(typingctx, targetctx, func, args, return_type, flags, locals, **kw):
        fm = fastmath.get(func)
        if fm:
            flags = flags.copy()
            flags.fastmath = FastMathOptions(fm)
        return base(typingctx, targetctx, func, args, return_type, flags, locals, **kw)

    pc.compile_extra = compile_extra


def build(out_dir: str | None = None, verbose: bool = True) -> dict:
    """Compile the kernels; returns the index written. Raises on failure (the old build removed)."""
    out_dir = out_dir or os.path.dirname(os.path.abspath(_jit.INDEX))
    index_path = os.path.join(out_dir, os.path.basename(_jit.INDEX))
    if os.path.exists(index_path):
        os.unlink(index_path)  # no index points at a half-written module
    t0 = time.perf_counter()
    _jit.FORCE_JIT = True
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's pending-deprecation notice
        try:
            import numba.pycc.compiler as pc
            from numba.pycc import CC
        except ImportError as e:
            raise RuntimeError(f"numba.pycc is not available ({e}): the kernels run on numba's JIT") from None
    from numba import types

    names = dict(types.__dict__, readonly=lambda t: t.copy(readonly=True))

    _release_gil_flags(pc)
    for m in KERNEL_MODULES:
        importlib.import_module(m)
    cc = CC("_aot", source_module=__name__)
    cc.target_cpu = "host"
    exports = []
    fastmath = {}
    _per_kernel_fastmath(pc, fastmath)
    for modname, qual, aot in _jit.DECLARED:
        if not aot or modname not in KERNEL_MODULES:
            continue
        disp = getattr(sys.modules[modname], qual)
        for i, spec in enumerate(aot):
            args = parse_spec(spec, names)
            disp.compile(args)  # numba's JIT (its cache) gives the return type
            sig = disp.overloads[tuple(args)].signature
            symbol = f"{modname.rsplit('.', 1)[1].lstrip('_')}__{qual}__{i}"
            cc.export(symbol, sig)(disp.py_func)
            if disp.targetoptions.get("fastmath"):
                fastmath[disp.py_func] = disp.targetoptions["fastmath"]
            exports.append({"symbol": symbol, "module": modname, "function": qual,
                            "key": [_jit.type_key(a) for a in args], "signature": str(sig)})
    with tempfile.TemporaryDirectory() as tmp:
        cc.output_dir = tmp
        cc.compile()
        built = os.path.join(tmp, cc._output_file)
        os.replace(built, os.path.join(out_dir, cc._output_file))
    flags = _jit._cpu_flags()
    index = {
        "built": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "numba": __import__("numba").__version__,
        "module": cc._output_file,
        "sources": _jit.source_hashes(sources()),
        "cpu_flags": None if flags is None else sorted(flags),
        "exports": exports,
    }
    tmp_index = index_path + ".tmp"
    with open(tmp_index, "w") as f:
        json.dump(index, f, indent=1)
    os.replace(tmp_index, index_path)
    if verbose:
        print(f"analysis kernels built ahead of time: {len(exports)} variants of "
              f"{len({(e['module'], e['function']) for e in exports})} kernels in "
              f"{time.perf_counter() - t0:.0f} s ({cc._output_file})")
    return index


def main(argv=None) -> int:
    try:
        build()
    except Exception as e:  # noqa: BLE001 - the JIT still serves; say why and do not fail the install
        print(f"analysis kernels: ahead-of-time build failed, numba's JIT will compile them instead: {e}",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
