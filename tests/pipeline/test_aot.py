"""analysis._jit and analysis._aot_build: kernels compiled ahead of time, the same numbers as numba's JIT.

``make install`` builds them; these tests hold it to that (a build that failed is a failure
here, not a silent fall back). The numbers are compared bit for bit with the JIT's, each side in
its own fresh interpreter (what a process imports and which code serves are the point).
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from imunoise.analysis import _jit

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _run(code: str, *args) -> str:
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code), *map(str, args)], capture_output=True,
                       text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_make_install_built_the_kernels_and_they_are_used():
    assert _jit.status() == "ahead-of-time", _jit.status()
    from imunoise.analysis.noise import _kernels

    assert isinstance(_kernels.odd_intervals, _jit.Kernel) and _kernels.odd_intervals.aot


def test_makefile_rebuilds_on_every_source_the_build_hashes():
    from imunoise.analysis import _aot_build

    mk = open(os.path.join(ROOT, "Makefile")).read()
    listed = mk.split("AOT_SRC :=", 1)[1].split("\n$(AOT_STAMP)", 1)[0].replace("\\", " ").split()
    assert sorted(listed) == sorted("analysis/" + p for p in _aot_build.sources())


# What the subprocess computes: the analysis of a Parquet and a CSV recording first (the path
# `imunoise analyze` takes, which must not import numba), then every deviation on inputs of every
# layout and dtype the engine accepts. Run once as built, once with the JIT forced.
_CASES = """
    import pickle, sys
    from imunoise.analysis import _jit
    _jit.FORCE_JIT = sys.argv[1] == "jit"
    import numpy as np
    from imunoise.analysis import io
    from imunoise.analysis.pipeline import analyze_path
    from imunoise.analysis.simulate.recording import static_recording
    out = {}
    rec = static_recording(600.0, 200.0, "bmi088", seed=3)
    for ext in ("parquet", "csv", "npy"):  # .npy: read-only memory-mapped strided columns
        p = f"{sys.argv[2]}/r.{ext}"
        io.write(rec, p)
        d = analyze_path(p)
        d.pop("created"); d.pop("source"); d.pop("engine")  # engine: the budget, from the free memory
        out[ext] = d
    out["numba_after_analyze"] = "numba" in sys.modules
    from imunoise import analysis
    rng = np.random.default_rng(7)
    y = rng.standard_normal((40_000, 3)) + 9.81
    inputs = {"1d": y[:, 0].copy(), "2d_c": y, "2d_f": np.asfortranarray(y), "strided": y[::2, 1],
              "f32": y.astype(np.float32), "f32_1d": y[:, 2].astype(np.float32)}
    np.save(f"{sys.argv[2]}/y.npy", np.c_[np.arange(len(y)), y])
    ro = np.load(f"{sys.argv[2]}/y.npy", mmap_mode="r")
    inputs.update(ro_2d=ro[:, 1:], ro_1d=ro[:, 2])
    for kind in ("adev", "oadev", "mdev", "tdev", "hdev", "ohdev", "totdev"):
        for name, a in inputs.items():
            for dt in ("freq", "phase"):
                r = getattr(analysis, kind)(a, rate=100.0, data_type=dt, taus="octave")
                out[(kind, name, dt)] = (r.tau, r.dev, r.lo, r.hi, r.edf, r.n, r.alpha)
    out["numba_at_end"] = "numba" in sys.modules
    sys.stdout.buffer.write(pickle.dumps(out))
"""


def _cases(mode: str, tmp) -> dict:
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(_CASES), mode, str(tmp)], capture_output=True,
                       timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr.decode()
    return pickle.loads(r.stdout)


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, float) and isinstance(b, float) and a != a:
        return b != b
    return a == b


def test_ahead_of_time_kernels_give_the_jit_numbers_bit_for_bit_and_analyze_imports_no_numba(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "j").mkdir()
    aot = _cases("aot", tmp_path / "a")
    jit = _cases("jit", tmp_path / "j")
    assert aot.pop("numba_after_analyze") is False, "imunoise analyze's path called a kernel variant not built"
    assert aot.pop("numba_at_end") is False, "a deviation called a kernel variant not built"
    jit.pop("numba_at_end")
    assert jit.pop("numba_after_analyze") is True
    assert aot.keys() == jit.keys()
    differ = [k for k in aot if not _same(aot[k], jit[k])]
    assert not differ, differ
    # and the analysis found what it should (not two equal empty results)
    assert aot["parquet"]["channels"]["gx"]["terms"]["N"]["value"] > 0


def test_value_keys_are_what_numba_typeof_makes_of_the_value():
    import numba

    base = np.arange(48.0).reshape(4, 3, 4)
    ro = np.arange(6.0)
    ro.flags.writeable = False
    unaligned = np.frombuffer(b"\0" + np.arange(4.0).tobytes(), dtype=np.float64, count=4, offset=1)
    values = [base, base[:, :, 0], base[0], np.asfortranarray(base[0]), base[0, ::2], base[0, 0],
              base.astype(np.float32)[0], np.arange(5), np.arange(5, dtype=np.int32), np.zeros(3, bool),
              ro, unaligned, 3, 2.5, True, np.float64(1.0), np.int64(2), np.int32(3), np.bool_(False),
              np.float32(1.5), np.empty((0, 3)), np.empty((5, 1)), np.empty((1, 5))]
    for v in values:
        assert _jit.value_key(v) == _jit.type_key(numba.typeof(v)), (v, numba.typeof(v))
    assert _jit.value_key("text") is None and _jit.value_key((1, 2)) is None


def test_a_call_of_other_types_goes_to_the_jit_and_is_right():
    from imunoise.analysis.deviation import _nb_diff
    from imunoise.analysis.noise import _kernels

    t = np.array([0.0, 1.0, 2.0, 5.0, 6.0, 6.0, 7.0])
    want = _kernels.odd_intervals.py_func(t, 1.5)  # the plain Python of the kernel: [2, 4]
    assert want.tolist() == [2, 4]
    # built: float64[::1]; a strided view, a read-only array and float32 are not
    strided = np.repeat(t, 2)[::2]
    ro = t.copy()
    ro.flags.writeable = False
    for arg in (t, strided, ro):
        assert np.array_equal(_kernels.odd_intervals(arg, 1.5), want)
    # a JIT-compiled fallback calls its module's other kernels (Kernel objects) through numba
    x = np.cumsum(np.random.default_rng(2).standard_normal(5000))
    ms = np.array([1, 3, 8], dtype=np.int64)
    ref = np.zeros(3)
    _nb_diff.fused_small.py_func(x, ms, 2, 0, x.size, ref)
    out = np.zeros(3)
    _nb_diff.fused_small(np.repeat(x, 2)[::2], ms, 2, 0, x.size, out)  # layout A: not built
    assert np.allclose(out, ref, rtol=1e-12, atol=0)


@pytest.mark.parametrize("damage, reason", [
    ("hash", "kernel sources changed"),
    ("cpu", "built on a CPU with features this one lacks"),
    ("missing", "not built"),
    ("symbol", "extension module lacks"),
    ("malformed", "/"),  # the index's path, then "malformed"
])
def test_a_stale_or_foreign_build_is_not_used(tmp_path, damage, reason):
    index = json.load(open(_jit.INDEX))
    if damage == "hash":
        k = next(iter(index["sources"]))
        index["sources"][k] = "0" * 64
    elif damage == "cpu":
        index["cpu_flags"] = sorted(set(index["cpu_flags"] or []) | {"imunoise_no_such_feature"})
    elif damage == "symbol":
        index["exports"][0]["symbol"] = "no_such_symbol"
    elif damage == "malformed":
        del index["exports"][0]["key"]
    path = tmp_path / "_aot.json"
    if damage != "missing":
        path.write_text(json.dumps(index))
    out = _run("""
        import sys
        from imunoise.analysis import _jit
        _jit.INDEX = sys.argv[1]
        from imunoise.analysis.noise import _kernels
        import numpy as np
        print(_jit.status())
        print(type(_kernels.odd_intervals).__name__)
        print(_kernels.odd_intervals(np.array([0.0, 1.0, 3.0]), 1.5).tolist())
    """, path)
    st, kind, res = out.splitlines()
    assert st.startswith("numba JIT: " + reason), st
    assert damage != "malformed" or "malformed: KeyError" in st, st
    assert kind == "CPUDispatcher"  # numba's own, as if never built
    assert res == "[1]"


def test_a_failed_build_leaves_no_index_and_does_not_fail_the_install(tmp_path):
    # a copy of the package whose build cannot compile (a kernel type numba does not know)
    (tmp_path / "imunoise").mkdir()
    shutil.copy(os.path.join(ROOT, "imunoise", "__init__.py"), tmp_path / "imunoise")
    pkg = tmp_path / "imunoise" / "analysis"
    shutil.copytree(os.path.join(ROOT, "analysis"), pkg, ignore=shutil.ignore_patterns("_aot*.so", "__pycache__"))
    (pkg / "_aot.json").write_text("{}")  # an old index, which must go
    src = (pkg / "noise" / "_kernels.py").read_text()
    src = src.replace('aot=("float64[::1], float64",)', 'aot=("float64[::1], no_such_type",)', 1)
    (pkg / "noise" / "_kernels.py").write_text(src)
    code = ("import sys; from imunoise import analysis; "
            "assert analysis.__file__.startswith(sys.argv[1]), analysis.__file__; "
            "from imunoise.analysis._aot_build import main; sys.exit(main())")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True,
                       timeout=600, cwd=tmp_path)
    assert r.returncode == 0
    assert "ahead-of-time build failed, numba's JIT will compile them instead" in r.stderr
    assert not (pkg / "_aot.json").exists()


def test_every_module_with_kernels_is_built():
    from imunoise.analysis import _aot_build

    found = set()
    for dirpath, _, files in os.walk(os.path.join(ROOT, "analysis")):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(dirpath, f)
                if "from imunoise.analysis._jit import njit" in open(path).read():
                    found.add("imunoise." + os.path.relpath(path, ROOT)[:-3].replace(os.sep, "."))
    assert found == set(_aot_build.KERNEL_MODULES)


def test_a_kernel_built_ahead_of_time_keeps_its_own_fastmath():
    """numba.pycc compiles every export with one set of flags; the build gives each its own
    ``fastmath`` (the lag-1 ACF sweep vectorises its sums with ``reassoc``: 1.4-2.4x). Without
    it the raw sums differ from the JIT's in the last bits, which the analysis then hides (the
    noise identification only rounds them), so the sweep's state is compared here directly."""
    import numba

    from imunoise.analysis.deviation import noise_id

    k = noise_id.lag1_sweep
    assert isinstance(k, _jit.Kernel) and k.targetoptions.get("fastmath")
    x = np.cumsum(np.random.default_rng(3).standard_normal(200_001))
    ms = np.array([1, 2, 4, 8, 16], dtype=np.int64)

    def run(f):
        st, nxt, cnt = noise_id.lag1_state(ms)
        f(x, 0, 0, x.shape[0], ms, 2, st, nxt, cnt)
        return st

    aot = run(k.aot[tuple(map(_jit.value_key, (x, 0, 0, x.shape[0], ms, 2, *noise_id.lag1_state(ms))))])
    assert np.array_equal(aot, run(k.jit))
    strict = run(numba.njit(nogil=True)(k.py_func))
    assert not np.array_equal(aot, strict)  # the comparison above can tell the two apart


def test_make_install_compiled_the_bytecode_python_will_use():
    """Where PYTHONDONTWRITEBYTECODE is set Python caches no bytecode, and every fresh `imunoise`
    compiled its modules from source again (0.1 s of an analysis); `make install` compiles them
    (Makefile, PYC_STAMP). Each pyc must match its source as the import system checks it: the
    source's mtime and size in the header."""
    import importlib.util
    import struct
    from pathlib import Path

    stale = []
    for pkg in ("analysis", "service", "acquisition"):
        for src in sorted(Path(ROOT, pkg).rglob("*.py")):
            if "__pycache__" in src.parts:
                continue
            pyc = Path(importlib.util.cache_from_source(str(src)))
            st = src.stat()
            try:
                head = pyc.read_bytes()[:16]
            except OSError:
                stale.append(f"{src.relative_to(ROOT)}: no bytecode")
                continue
            flags, mtime, size = struct.unpack("<III", head[4:16])
            if head[:4] != importlib.util.MAGIC_NUMBER or flags != 0 or mtime != int(st.st_mtime) & 0xFFFFFFFF \
                    or size != st.st_size & 0xFFFFFFFF:
                stale.append(f"{src.relative_to(ROOT)}: bytecode out of date")
    assert not stale, f"run `make install` ({len(stale)}): " + "; ".join(stale[:5])
