"""A cheaper numba start-up: its BLAS probe answered without importing all of scipy.linalg.

Why: the first compiled kernel a process loads initialises numba's CPU target, which imports
``numba.np.arraymath``, whose module-level ``_check_blas()`` runs ``import scipy.linalg.cython_blas``
only to learn whether BLAS is there. That import first executes the whole ``scipy.linalg``
package (its array-API layer clones numpy, which imports ``numpy.f2py``): 0.15 to 0.25 s of
single-threaded Python in every fresh ``imunoise analyze``, where no kernel calls BLAS.
(Measured with ``python -X importtime``; see docs/noise-model.md, "Speed".)

:func:`preload` loads the very extension module numba asks for, ``scipy.linalg.cython_blas``,
from its file and registers it under its own name, so numba's probe finds it; :func:`release`,
called once the target is initialised, takes the entry out again, so a later
``import scipy.linalg`` (calibration, the service) runs exactly as it would have: the package
imports the module itself and gets the same module object (Cython caches it). If
``scipy.linalg`` was imported in between, its missing attribute is set instead. Any failure
leaves everything as numba would have done it.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
import threading

NAME = "scipy.linalg.cython_blas"
_lock = threading.Lock()
_ours = None  # the module object we registered, until release()


def _path() -> str | None:
    spec = importlib.util.find_spec("scipy")  # the top-level package only: cheap, runs nothing
    if spec is None or not spec.submodule_search_locations:
        return None
    for root in spec.submodule_search_locations:
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            p = os.path.join(root, "linalg", "cython_blas" + suffix)
            if os.path.isfile(p):
                return p
    return None


def preload() -> bool:
    """Register ``scipy.linalg.cython_blas`` before numba's target starts; True if we did.

    Does nothing when numba's target is already initialised, when scipy.linalg or the module is
    already imported, or when the file is not where a scipy wheel puts it.
    """
    global _ours
    with _lock:
        if _ours is not None or NAME in sys.modules or "scipy.linalg" in sys.modules \
                or "numba.np.arraymath" in sys.modules:
            return False
        try:
            path = _path()
            if path is None:
                return False
            spec = importlib.util.spec_from_file_location(NAME, path)
            mod = importlib.util.module_from_spec(spec)
            sys.modules[NAME] = mod
            spec.loader.exec_module(mod)
        except Exception:  # noqa: BLE001 - numba then imports it the usual way
            sys.modules.pop(NAME, None)
            return False
        _ours = mod
        return True


def release() -> None:
    """Undo :func:`preload`'s registration (keep it if scipy.linalg has been imported meanwhile)."""
    global _ours
    with _lock:
        mod, _ours = _ours, None
        if mod is None:
            return
        pkg = sys.modules.get("scipy.linalg")
        if pkg is not None:  # imported while ours was registered: it found ours; make it whole
            if not hasattr(pkg, "cython_blas"):
                setattr(pkg, "cython_blas", mod)
        elif sys.modules.get(NAME) is mod:
            del sys.modules[NAME]
