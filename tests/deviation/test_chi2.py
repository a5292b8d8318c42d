"""analysis.chi2 loads scipy's compiled special functions without importing scipy.special, and
gives exactly scipy.special's numbers (the same functions), or falls back to the package."""

import json
import subprocess
import sys

import numpy as np

PROBE = r"""
import json, sys
import numpy as np
from imunoise.analysis import chi2
k = np.array([1.0, 2.0, 7.5, 49.0, 1000.0, 3.3e6])
out = {"ppf": chi2.ppf(0.025, k).tolist(), "isf": chi2.isf(0.025, k).tolist(),
       "sf": chi2.sf(1.1 * k, k).tolist(), "package_loaded": "scipy.special" in sys.modules,
       "loader": type(chi2._special()).__name__ + ":" + chi2._special().__name__}
from scipy import special
out["same_functions"] = all(getattr(chi2._special(), f) is getattr(special, f) for f in chi2._NEEDED)
out["ref"] = {"ppf": (2 * special.gammaincinv(k / 2, 0.025)).tolist(),
              "isf": (2 * special.gammainccinv(k / 2, 0.025)).tolist(),
              "sf": special.chdtrc(k, 1.1 * k).tolist()}
print(json.dumps(out))
"""


def _probe(prelude: str = "") -> dict:
    r = subprocess.run([sys.executable, "-c", prelude + PROBE], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_a_fresh_process_gets_scipys_functions_without_the_package():
    out = _probe()
    assert out["package_loaded"] is False  # scipy.special's __init__ (0.15 s) was not run
    assert out["loader"] == "module:scipy.special._special_ufuncs"
    assert out["same_functions"] is True  # the package, imported afterwards, holds the same ones
    for key in ("ppf", "isf", "sf"):  # bit for bit: the same functions on the same arguments
        assert out[key] == out["ref"][key], key


def test_with_scipy_special_imported_the_package_is_used():
    out = _probe("import scipy.special\n")
    assert out["loader"] == "module:scipy.special"
    assert out["same_functions"] is True
    for key in ("ppf", "isf", "sf"):
        assert out[key] == out["ref"][key], key


def test_sf_is_chdtrc_at_its_edges():
    from scipy import special

    from imunoise.analysis import chi2

    k = np.array([3.0, 0.0, -1.0, 3.0, 3.0, np.inf, 3.0, 1e-300])
    x = np.array([-1.0, 1.0, 1.0, 0.0, np.inf, 3.0, np.nan, 1.0])
    np.testing.assert_array_equal(chi2.sf(x, k), special.chdtrc(k, x))
