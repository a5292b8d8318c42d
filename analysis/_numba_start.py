"""A cheaper numba start-up: BLAS and LAPACK found without importing all of scipy.linalg.

Why: the first compiled kernel a process loads initialises numba's CPU target, which imports
``numba.np.arraymath``, whose module-level ``_check_blas()`` runs ``import scipy.linalg.cython_blas``
only to learn whether BLAS is there; loading a kernel that calls ``np.linalg.svd`` or ``@`` (the
fit's pseudo-inverse) imports ``scipy.linalg.cython_lapack`` for the function pointers. Either
import first executes the whole ``scipy.linalg`` package (its array-API layer clones numpy,
which imports ``numpy.f2py``): 0.15 to 0.25 s of single-threaded Python in every fresh
``imunoise analyze``, which needs two small extension modules of it. (Measured with
``python -X importtime``; see docs/noise-model.md, "Speed".)

:func:`preload` loads the very extension modules numba asks for from their files and registers
them under their own names, so numba finds them; :func:`release`, called once the kernels are
loaded, takes the entries out again, so a later ``import scipy.linalg`` (calibration, the
service) runs exactly as it would have: the package imports the modules itself and gets the same
module objects (Cython caches them). If ``scipy.linalg`` was imported in between, its missing
attributes are set instead. Any failure leaves everything as numba would have done it.

:func:`defer_registries` spares the rest of the target's start-up where nothing is compiled.
Before loading a kernel from its on-disk cache, numba refreshes its target context: it imports
its lowering and typing implementations for all of Python and numpy (``numba.cpython.*``,
``numba.np.*``, typed containers, jitclass) and installs their registries, 0.2 to 0.3 s of
Python, needed to *compile* a function but not to load compiled code: a cached kernel is object
code, a function descriptor and an environment (whose module, e.g. ``numba.np.arraymath`` for a
kernel that inlined ``np.sort``, pickle imports itself). So the first cache load initialises only
the runtime (NRT, which the loaded code calls) and loads; a miss, or a load that fails, goes the
stock way (refresh, then numba compiles, and its compiler refreshes again), and from then on every
load does. (Measured: the first kernel of ``imunoise.analysis.noise._kernels.warm_up`` 0.24 s stock, 0.04 s
deferred; numba 0.68.)
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
import threading

MODULES = ("cython_blas", "cython_lapack")  # in scipy.linalg
_lock = threading.Lock()
_ours: dict = {}  # short name -> the module object we registered, until release()


def _path(short: str) -> str | None:
    return scipy_extension("linalg", short)


def scipy_extension(subpackage: str, short: str) -> str | None:
    """The file of scipy's compiled module ``scipy.<subpackage>.<short>`` where a scipy wheel puts
    it, without importing scipy; None if it is not there (also :mod:`imunoise.analysis.chi2`)."""
    spec = importlib.util.find_spec("scipy")  # the top-level package only: cheap, runs nothing
    if spec is None or not spec.submodule_search_locations:
        return None
    for root in spec.submodule_search_locations:
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            p = os.path.join(root, subpackage, short + suffix)
            if os.path.isfile(p):
                return p
    return None


def preload() -> bool:
    """Register ``scipy.linalg.cython_blas`` and ``cython_lapack`` before numba's target starts.

    True if we did: the caller then owns the registration and must call :func:`release` (a
    caller that got False must not). Does nothing when numba's target is already initialised,
    when scipy.linalg or one of the modules is already imported, or when a file is not where a
    scipy wheel puts it. Until :func:`release`, ``scipy.linalg`` imported by another thread
    lacks the two attributes (``from scipy.linalg import cython_blas`` still works): call it
    where nothing else imports scipy.linalg meanwhile.
    """
    with _lock:
        names = [f"scipy.linalg.{m}" for m in MODULES]
        if _ours or "scipy.linalg" in sys.modules or "numba.np.arraymath" in sys.modules \
                or any(n in sys.modules for n in names):
            return False
        loaded = {}
        try:
            for short, name in zip(MODULES, names):
                path = _path(short)
                if path is None:
                    raise ImportError(short)
                spec = importlib.util.spec_from_file_location(name, path)
                mod = importlib.util.module_from_spec(spec)
                spec.loader.exec_module(mod)  # registered only once whole: no thread sees it half-made
                if sys.modules.setdefault(name, mod) is mod:
                    loaded[short] = mod
        except Exception:  # noqa: BLE001 - numba then imports them the usual way
            for short, mod in loaded.items():
                if sys.modules.get(f"scipy.linalg.{short}") is mod:
                    del sys.modules[f"scipy.linalg.{short}"]
            return False
        _ours.update(loaded)
        return bool(loaded)


def defer_registries() -> bool:
    """Let numba load cached kernels without refreshing its target context first (see above).

    Process-wide and idempotent; True if in place. Does nothing (False) where numba or the parts
    of it this relies on (``Cache.load_overload``, ``Cache._load_overload``, the runtime's
    ``initialize``) are not there: loads then go the stock way.
    """
    with _lock:
        try:
            # the package first, as every other importer does: importing a submodule first takes
            # its module lock before the package's, and a thread importing numba meanwhile then
            # meets numba.core.caching half made ("cannot import name 'NullCache'")
            import numba  # noqa: F401
            from numba.core import caching
            from numba.core.runtime import rtsys
        except ImportError:
            return False
        cls = caching.Cache
        stock = cls.__dict__.get("load_overload")
        if getattr(stock, "_imunoise_deferred", False):
            return True
        if stock is None or not callable(getattr(cls, "_load_overload", None)) \
                or not callable(getattr(rtsys, "initialize", None)):
            return False
        state = {"stock": False}  # True after a miss: numba compiles, so refresh as it would

        def load_overload(self, sig, target_context):
            if not state["stock"]:
                try:
                    rtsys.initialize(target_context)  # what the target's refresh does first
                    data = self._load_overload(sig, target_context)
                except Exception:  # noqa: BLE001 - any doubt: the stock path, which refreshes
                    data = None
                if data is not None:
                    return data
                state["stock"] = True
            return stock(self, sig, target_context)

        load_overload._imunoise_deferred = True
        load_overload.__doc__ = stock.__doc__
        cls.load_overload = load_overload
        return True


def release() -> None:
    """Undo :func:`preload`'s registrations (keep them if scipy.linalg has been imported meanwhile)."""
    with _lock:
        mods = dict(_ours)
        _ours.clear()
        pkg = sys.modules.get("scipy.linalg")
        for short, mod in mods.items():
            name = f"scipy.linalg.{short}"
            if pkg is not None:  # imported while ours were registered: it found ours; make it whole
                if not hasattr(pkg, short):
                    setattr(pkg, short, mod)
            elif sys.modules.get(name) is mod:
                del sys.modules[name]
