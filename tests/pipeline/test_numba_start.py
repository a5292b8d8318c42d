"""analysis._numba_start: numba's BLAS probe answered early, and nothing left behind.

Each case runs in a fresh interpreter (the point is what a new process imports).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap


def _run(code: str) -> str:
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_preload_spares_scipy_linalg_and_a_later_import_is_whole():
    out = _run("""
        import sys
        import numpy as np
        from analysis import _numba_start as s
        assert s.preload()
        blas = sys.modules["scipy.linalg.cython_blas"]
        from analysis.noise import _kernels
        _kernels.warm_up()                     # numba's target starts: its BLAS probe ran
        assert "numba.np.arraymath" in sys.modules
        assert "scipy.linalg" not in sys.modules, "the probe imported all of scipy.linalg"
        s.release()
        assert "scipy.linalg.cython_blas" not in sys.modules
        import numba
        a = np.random.default_rng(1).random((30, 30))
        dot = numba.njit(lambda x, y: np.dot(x, y))   # BLAS through numba still works
        assert np.allclose(dot(a, a), a @ a)
        import scipy.linalg
        assert scipy.linalg.cython_blas is blas        # the same module, as the package's attribute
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
        import scipy.linalg
        s.release()
        assert scipy.linalg.cython_blas is blas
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
