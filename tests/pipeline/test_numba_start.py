"""analysis._numba_start: numba's BLAS and LAPACK found early, and nothing left behind.

Each case runs in a fresh interpreter (the point is what a new process imports).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap


def _run(code: str) -> str:
    # 600 s: in a fresh clone the first of these compiles the kernels (numba's cache is empty)
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_preload_spares_scipy_linalg_and_a_later_import_is_whole():
    out = _run("""
        import sys
        import numpy as np
        from analysis import _numba_start as s
        assert s.preload()
        blas = sys.modules["scipy.linalg.cython_blas"]
        lapack = sys.modules["scipy.linalg.cython_lapack"]
        from analysis.noise import _kernels, fit
        _kernels.warm_up()                     # numba's target starts: its BLAS probe ran
        fit.warm_up()                          # a kernel calling LAPACK (np.linalg.svd) loaded
        assert "numba.np.arraymath" in sys.modules
        assert "scipy.linalg" not in sys.modules, "numba imported all of scipy.linalg"
        s.release()
        assert "scipy.linalg.cython_blas" not in sys.modules
        assert "scipy.linalg.cython_lapack" not in sys.modules
        import numba
        a = np.random.default_rng(1).random((30, 30))
        dot = numba.njit(lambda x, y: np.dot(x, y))   # BLAS and LAPACK through numba still work
        svals = numba.njit(lambda x: np.linalg.svd(x)[1])
        assert np.allclose(dot(a, a), a @ a)
        assert np.allclose(svals(a), np.linalg.svd(a)[1])
        import scipy.linalg
        assert scipy.linalg.cython_blas is blas        # the same modules, as the package's attributes
        assert scipy.linalg.cython_lapack is lapack
        assert np.allclose(scipy.linalg.solve(a, a), np.eye(30))
        print("ok")
    """)
    assert out == "ok"


def test_scipy_linalg_imported_while_preloaded_gets_its_attribute():
    out = _run("""
        import sys
        from analysis import _numba_start as s
        assert s.preload()
        blas = sys.modules["scipy.linalg.cython_blas"]
        lapack = sys.modules["scipy.linalg.cython_lapack"]
        import scipy.linalg
        s.release()
        assert scipy.linalg.cython_blas is blas and scipy.linalg.cython_lapack is lapack
        assert sys.modules["scipy.linalg.cython_blas"] is blas
        print("ok")
    """)
    assert out == "ok"


def test_preload_stands_aside_once_scipy_linalg_or_numba_target_is_there():
    out = _run("""
        import scipy.linalg
        from analysis import _numba_start as s
        print(s.preload())
        s.release()
        import scipy.linalg.cython_blas
        assert scipy.linalg.cython_blas.__name__ == "scipy.linalg.cython_blas"
    """)
    assert out == "False"


def test_only_the_owner_releases_and_a_missing_file_changes_nothing():
    out = _run("""
        import sys
        from analysis import _numba_start as s
        assert s.preload() is True
        assert s.preload() is False                      # a second caller gets no ownership
        assert "scipy.linalg.cython_blas" in sys.modules  # and (not releasing) leaves the first's alone
        s.release()
        assert "scipy.linalg.cython_blas" not in sys.modules
        s._path = lambda short: None                     # scipy laid out otherwise: numba's own way
        assert s.preload() is False
        assert "scipy.linalg.cython_blas" not in sys.modules and not s._ours
        print("ok")
    """)
    assert out == "ok"


def test_analyze_path_with_a_calibration_does_not_preload(tmp_path):
    """Applying a calibration imports scipy.linalg in the main thread while the kernels load."""
    out = _run(f"""
        from analysis import pipeline, _numba_start as s
        calls, made = [], []
        real = s.preload
        s.preload = lambda: calls.append(1) or real()
        Real = pipeline._WarmUp
        pipeline._WarmUp = lambda preload=True: made.append(preload) or Real(preload)
        for cal in ("{tmp_path}/CAL.json", None):
            try:
                pipeline.analyze_path("{tmp_path}/missing.parquet", calibration=cal)
            except Exception:
                pass
        assert made == [False, True], made
        assert calls == [1], calls
        print("ok")
    """)
    assert out == "ok"
