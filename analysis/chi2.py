"""Chi-squared quantiles and tail probabilities from scipy's special functions.

``scipy.stats`` costs 0.3-0.6 s to import in a fresh process (more than a calibration fit or a
short analysis); the functions needed here are one special-function call each: the
chi-squared distribution with ``k`` degrees of freedom is a gamma distribution of shape ``k/2``
and scale 2, so ``ppf(q, k) = 2 P^-1(k/2, q)`` and ``isf(p, k) = 2 Q^-1(k/2, p)`` (``P``, ``Q``
the regularised lower and upper incomplete gamma functions, ``scipy.special.gammaincinv`` and
``gammainccinv``) and ``sf(x, k) = Q(k/2, x/2)`` (``scipy.special.gammaincc``, which is what
``chdtrc`` computes). All take scalars or arrays.

Why not ``import scipy.special``: that takes ~0.15 s of CPU (scipy 1.17 clones the numpy
namespace for its array-API layer), which on two cores slowed ``imunoise analyze`` of the 12 h,
200 Hz bench file by 0.075 s even on a helper thread (median of 16 alternating pairs). The
three functions live in one compiled module, ``scipy.special._special_ufuncs``, which loads on
its own in ~10 ms; :func:`_special` loads it from its file without the package's
``__init__`` (scipy.special, imported later by anyone, then holds the very same functions).
Where that module is not there or lacks a function (another scipy), or scipy.special is already
imported, the package is used as before: the numbers are the same either way.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import threading

import numpy as np


_NEEDED = ("gammaincinv", "gammainccinv", "gammaincc")
_fns = None
_lock = threading.Lock()


def _special():
    """An object with scipy's ``gammaincinv``, ``gammainccinv`` and ``gammaincc``."""
    global _fns
    if _fns is None:
        with _lock:
            if _fns is None:
                _fns = _ufuncs_module() or importlib.import_module("scipy.special")
    return _fns


def _ufuncs_module():
    """``scipy.special._special_ufuncs`` loaded from its file (see the module), or None."""
    if "scipy.special" in sys.modules:
        return None
    try:
        from imunoise.analysis._numba_start import scipy_extension

        name = "scipy.special._special_ufuncs"
        if name in sys.modules:
            mod = sys.modules[name]
        else:
            path = scipy_extension("special", "_special_ufuncs")
            if path is None:
                return None
            spec = importlib.util.spec_from_file_location(name, path)
            mod = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(mod)
    except Exception:  # noqa: BLE001 - any trouble: the package, the usual way
        return None
    return mod if all(callable(getattr(mod, f, None)) for f in _NEEDED) else None


def _out(v):
    return float(v) if np.ndim(v) == 0 else v


def ppf(q, k):
    """Quantile: the x with P(chi2_k <= x) = q (as ``scipy.stats.chi2.ppf(q, k)``)."""
    return _out(2.0 * _special().gammaincinv(np.divide(k, 2.0), q))


def isf(p, k):
    """Upper quantile: the x with P(chi2_k > x) = p (as ``scipy.stats.chi2.isf(p, k)``)."""
    return _out(2.0 * _special().gammainccinv(np.divide(k, 2.0), p))


def sf(x, k):
    """Tail probability P(chi2_k > x) (as ``scipy.stats.chi2.sf(x, k)``)."""
    return _out(_special().gammaincc(np.divide(k, 2.0), np.divide(x, 2.0)))


def warm_up() -> None:
    """Load the special functions (what the first call would do), e.g. from a helper thread."""
    _special()
