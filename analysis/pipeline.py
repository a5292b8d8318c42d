"""The analysis pipeline: a recording in, the ``imunoise.analysis/1`` JSON (a dict) out.

``analyze(recording)`` runs, per channel:

1. the data checks and the clean stretch (:func:`imunoise.analysis.noise.checks.prepare`);
2. the overlapping Allan deviation at octave taus, all channels in one 2-D call
   (``analysis.oadev(data, rate, "freq", "octave", confidence=0.95)``);
3. the fit of the IEEE Std 952 model
   ``sigma^2(tau) = 3 Q^2/tau^2 + N^2/tau + (2 ln 2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2``
   with 95 % profile-likelihood intervals (:func:`imunoise.analysis.noise.fit.fit_avar`), carrying any
   detected spectral line as an extra term;
4. the classic slope reading beside it (:func:`imunoise.analysis.noise.slope.slope_reading`).

The JSON (keys are a contract read by the service and the exports; new keys may be added)::

    {"schema": "imunoise.analysis/1", "source": str, "rate_hz": float, "duration_s": float,
     "samples": int, "checks": [...], "channels": {"gx": {"sensor": "gyro", "unit": "rad/s",
       "tau": [...], "adev": [...], "lo": [...], "hi": [...],
       "terms": {"Q": T, "N": T, "B": T, "K": T, "R": T}, "slope": {...}, "checks": [...],
       "fit": {...}}, ...}}

with ``T = {"value": float|None, "lo": float|None, "hi": float|None, "unit": SI unit, "human":
[{"value", "lo", "hi", "unit"}], "status": "estimated"|"weak"|"upper_limit"|"not_fitted", "reason"}``;
lo/hi the 95 % interval (for a null value: 0 and the 95 % upper limit). Each slope reading is a
``T`` too, with status ``"estimated"``, ``"no_slope"`` (the curve has no stretch of that slope) or
``"not_offered"`` (read on taus the checks attribute to a spectral line, the output filter's roll-off
or taus the fit leaves out: value null, the reason), ``tau``, ``slope``, ``tau_span`` and its
agreement with the fit (:func:`imunoise.analysis.noise.slope.agreement`): ``agrees_with_fit``
true|false|null, ``ratio_to_fit``, ``agreement`` (the sentence); ``slope`` also holds
``excluded_taus`` (those stretches) and ``agreement_rule``. ``duration_s`` and
``samples`` describe the stretch analysed; ``input`` the whole recording.
"""

from __future__ import annotations

import datetime as _dt
import math
import threading

import numpy as np

from imunoise.analysis.errors import ImunoiseError
from imunoise.analysis.noise import slope as _slope
from imunoise.analysis.noise import units as _units
from imunoise.analysis.noise.model import SLOPES, TERMS, asymptote, si_unit
from imunoise.analysis.noise.slope import slope_reading
from imunoise.analysis.types import SI_UNIT, Recording, sensor_of

# The checks, the deviation engine and the fit (numba, scipy.special) are imported where they are
# used: importing them and loading their compiled kernels is ~0.5 s of Python that analyze_path
# overlaps with reading the file (see _WarmUp).

SCHEMA = "imunoise.analysis/1"
CONFIDENCE = 0.95
#: the options of :func:`analyze` and :func:`analyze_chunked` (any other is a TypeError)
OPTIONS = frozenset({"channels", "trim_warmup", "full_scale", "taus", "max_tau_fraction", "fit_lines", "terms"})


def _f(x):
    """A float for JSON (NaN and inf become None)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _fl(a):
    return [_f(v) for v in np.asarray(a, dtype=float).ravel()]


def _term_json(sensor: str, term: str, value, lo, hi, *, status: str, reason=None, extra=None) -> dict:
    d = {"value": _f(value), "lo": _f(lo), "hi": _f(hi), "unit": si_unit(sensor, term), "status": status}
    d["human"] = [
        {"value": _f(_units.to_human(sensor, term, value, u)), "lo": _f(_units.to_human(sensor, term, lo, u)),
         "hi": _f(_units.to_human(sensor, term, hi, u)), "unit": u}
        for u in _units.human_units(sensor, term)
    ]
    if reason:
        d["reason"] = reason
    if extra:
        d.update(extra)
    return d


class _Progress:
    def __init__(self, fn):
        self.fn = fn

    def __call__(self, frac: float, msg: str):
        if self.fn is not None:
            self.fn(float(min(max(frac, 0.0), 1.0)), msg)


def _lines_as_extra(lines: list, rate: float, tau: np.ndarray, avar: np.ndarray) -> dict:
    """Spectral lines big enough to bend the ADEV curve (over 2 % of it somewhere), as fit columns."""
    from imunoise.analysis.noise import checks as _checks

    extra = {}
    for k, ln in enumerate(lines):
        fn = _checks.line_avar(ln["f_hz"], rate, ln.get("resolution_hz", 0.0))
        contrib = ln["amplitude"] ** 2 * fn(tau)
        if np.any(contrib > 0.02 * avar):
            extra[f"line{k}"] = fn
    return extra


def _channel(name, x_res, prep, n_phase, rate, options) -> dict:
    from imunoise.analysis.noise import checks as _checks
    from imunoise.analysis.noise.fit import MAX_TAU_FRACTION, fit_avar

    sensor = sensor_of(name)
    tau, dev, lo, hi = x_res.tau, x_res.dev, x_res.lo, x_res.hi
    ch_checks = list(prep.channel_checks.get(name, []))
    out = {
        "sensor": sensor,
        "unit": SI_UNIT[sensor],
        "tau": _fl(tau),
        "adev": _fl(dev),
        "lo": _fl(lo),
        "hi": _fl(hi),
        "edf": _fl(x_res.edf),
        "n": [int(v) for v in np.asarray(x_res.n).ravel()],
        "curve_confidence": CONFIDENCE,
    }
    out["mean"] = _f(x_res.mean)  # the engine's compensated mean of the samples
    avar = dev**2
    lines = prep.lines.get(name, [])
    extra = _lines_as_extra(lines, rate, tau, avar) if options.get("fit_lines", True) else {}
    terms_req = tuple(options.get("terms", TERMS))
    max_frac = float(options.get("max_tau_fraction", MAX_TAU_FRACTION))
    terms = {}
    fitinfo = {"method": "log-space GLS with the model covariance between taus, NNLS, profile likelihood"}
    try:
        fit = fit_avar(tau, avar, x_res.m, n_phase, rate, terms=terms_req, confidence=CONFIDENCE,
                       max_tau_fraction=max_frac, extra=extra)
    except ValueError as e:
        fit = None
        ch_checks.append(_checks.Check("fit_failed", "error", f"no fit: {e}", name))
        for t in TERMS:
            terms[t] = _term_json(sensor, t, None, None, None, status="not_fitted", reason=str(e))
    if fit is not None:
        for t in TERMS:
            te = fit.terms[t]
            if te.value is not None:
                st = "weak" if te.lo == 0.0 else "estimated"  # weak: the interval reaches zero
            elif te.reason and te.reason.startswith("not fitted"):
                st = "not_fitted"
            else:
                st = "upper_limit"
            terms[t] = _term_json(sensor, t, te.value, te.lo, te.hi, status=st, reason=te.reason)
        grid = np.geomspace(tau[0], tau[-1], 120) if len(tau) > 1 else tau
        asym = {}
        for t in TERMS:
            v = fit.terms[t].value
            if v is not None:
                asym[t] = _fl(asymptote(grid, t, v))
        fitinfo.update({
            "tau": _fl(grid),
            "adev": _fl(fit.adev(grid)),
            "adev_at_tau": _fl(fit.adev(tau)),
            "asymptotes": asym,
            "tau_fitted": [_f(fit.tau[0]), _f(fit.tau[-1])],
            "points": int(len(fit.tau)),
            "chi2": _f(fit.chi2),
            "dof": int(fit.dof),
            "p_value": _f(fit.p_value),
            # the factor on the chi2 threshold of the profile likelihood (a variance factor), and its
            # square root, the factor on the intervals' widths in sigma that the checks and the
            # dashboard quote ("intervals widened by a factor ...")
            "interval_inflation": _f(fit.inflation),
            "interval_widening": _f(math.sqrt(fit.inflation)),
            "lines": [dict(ln, fitted_avar_coef=_f(fit.extra.get(f"line{k}")))
                      for k, ln in enumerate(lines) if f"line{k}" in fit.extra],
        })
        if not fit.correlated:
            fitinfo["method"] = ("log-space least squares with independent errors (the fit with the model covariance "
                                 "between taus left the curve), NNLS, profile likelihood")
            ch_checks.append(_checks.Check(
                "fit_independent", "warning",
                "the model misfits so badly that the fit with its correlation between taus left the measured curve "
                f"(mean squared standardized residual {fit.correlated_z2:.3g}); fitted with independent errors "
                "instead, whose intervals ignore that correlation and may be too narrow", name, {"correlated_z2": fit.correlated_z2}))
        if fit.excluded_short:
            ch_checks.append(_checks.Check(
                "short_taus", "info",
                f"the {fit.excluded_short} shortest tau(s) (below {fit.tau[0]:.4g} s) left out of the fit: they do not "
                "follow the IEEE model (the sensor's output filter correlates neighbouring samples)", name,
                {"excluded": int(fit.excluded_short), "tau_start": float(fit.tau[0])}))
        if fit.inflation > 1.0:
            ch_checks.append(_checks.Check(
                "misfit", "warning",
                f"the five-term model does not describe the curve within its uncertainty (chi2 = {fit.chi2:.3g} "
                f"for {fit.dof} degrees of freedom, p = {fit.p_value:.2g}); intervals widened by a factor "
                f"{math.sqrt(fit.inflation):.3g}", name, {"chi2": fit.chi2, "dof": fit.dof}))
        q = prep.quant_step.get(name)
        nval = fit.terms["N"].value
        if q is not None and nval:
            nq = q / math.sqrt(12.0 * rate)
            share = (nq / nval) ** 2
            if share > 0.1:
                ch_checks.append(_checks.Check(
                    "quantization_noise", "warning",
                    f"output rounding contributes {100 * share:.2g} % of the white-noise variance N^2", name,
                    {"share": share}))
    out["terms"] = terms
    max_tau = max_frac * n_phase / rate
    sl = slope_reading(tau, dev, lo, hi, max_tau=max(max_tau, tau[min(2, len(tau) - 1)]))
    # the taus the checks attribute to something else than the five terms: no reading is offered there
    periodic = [ln for c in ch_checks if c.code == "periodic" for ln in (c.data or {}).get("lines", [])]
    skip = _slope.stretches_not_read(tau, dev, lines=periodic, rate_hz=rate,
                                     fit_tau=None if fit is None else fit.tau,
                                     short_excluded=0 if fit is None else int(fit.excluded_short))
    slope = {}
    for t in TERMS:
        r = sl[t]
        extra_keys = {k: r[k] for k in ("tau", "slope", "read_at", "note", "tau_span") if r.get(k) is not None}
        where = _slope.on_stretch(r, skip)
        if where is not None:
            why = (f"not offered: read at tau = {r['tau']:.4g} s (local slope {r['slope']:+.2f}), "
                   f"on taus {where['from']:.4g} to {where['to']:.4g} s where {where['reason']}")
            extra_keys.update({"agrees_with_fit": None, "ratio_to_fit": None, "agreement": why})
            slope[t] = _term_json(sensor, t, None, None, None, status="not_offered", reason=why, extra=extra_keys)
            continue
        extra_keys.update(_slope.agreement(r["value"], terms[t], unit=si_unit(sensor, t), tau=r.get("tau")))
        slope[t] = _term_json(sensor, t, r["value"], r["lo"], r["hi"],
                              status="estimated" if r["value"] is not None else "no_slope",
                              reason=r.get("reason"), extra=extra_keys)
    slope["excluded_taus"] = skip
    slope["agreement_rule"] = _slope.AGREEMENT_RULE
    slope["tau_min"] = _f(sl["tau_min"])
    slope["adev_min"] = _f(sl["adev_min"])
    slope["method"] = ("IEEE Std 952 slope reading: N on the -1/2 line at 1 s, K on the +1/2 line at 3 s, "
                       "B = sigma_min / 0.664, Q on the -1 line at sqrt(3) s, R on the +1 line at sqrt(2) s")
    out["slope"] = slope
    out["fit"] = fitinfo
    out["checks"] = [c.as_dict() for c in ch_checks]
    return out


def analyze(recording: Recording, *, progress=None, **options) -> dict:
    """Analyse a static recording: the five IEEE Std 952 noise terms per channel, with checks.

    Model: ``sigma^2(tau) = 3 Q^2/tau^2 + N^2/tau + (2 ln 2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2``
    (Q rad | m/s; N rad/s/sqrt(Hz) | m/s^2/sqrt(Hz), Kalibr's noise density; B rad/s | m/s^2;
    K rad/s^2/sqrt(Hz) | m/s^3/sqrt(Hz), Kalibr's random walk; R rad/s^2 | m/s^3).

    Parameters
    ----------
    recording : Recording
    progress : callable(fraction, message), optional
        Called as the work proceeds (0..1).
    channels : sequence of str or comma-separated str, optional
        Channels to analyse (default: all of the recording).
    trim_warmup : bool, default False
        Drop a detected warm-up transient from the start.
    full_scale : dict, optional
        channel -> full scale (SI) for the saturation check.
    taus : str or array, default "octave"
        Taus of the ADEV curve (the fit's covariance model needs m strictly increasing).
    max_tau_fraction : float, default 0.2
        Longest tau fitted, as a fraction of the stretch.
    fit_lines : bool, default True
        Carry detected spectral lines as extra fit terms.
    terms : sequence of str, default ("Q", "N", "B", "K", "R")
        Terms to fit.

    Returns
    -------
    dict
        The ``imunoise.analysis/1`` document (plain Python types; see the module docstring).
    """
    from imunoise.analysis import oadev
    from imunoise.analysis.noise import checks as _checks

    consume = bool(options.pop("_consume", False))  # analyze_path's own recording: samples may be overwritten
    unknown = set(options) - OPTIONS
    if unknown:
        raise TypeError(f"analyze() got unknown option(s): {', '.join(sorted(unknown))}")
    prog = _Progress(progress)
    prog(0.0, "checking the data")
    prep = _checks.prepare(recording, channels=options.get("channels"),
                           trim_warmup=bool(options.get("trim_warmup", False)),
                           full_scale=options.get("full_scale"))
    rec, rate = prep.recording, prep.rate_hz
    n = len(rec)
    prog(0.15, f"Allan deviation of {len(rec.channels)} channel(s) x {n} samples")
    pre = _prefetch(n + 1, rate, options)
    try:
        res = oadev(rec.data, rate, "freq", options.get("taus", "octave"), confidence=CONFIDENCE, overwrite=consume)
    except ValueError as e:
        raise ImunoiseError(f"cannot compute the Allan deviation: {e}") from None
    finally:
        if pre is not None:
            pre.join()
    t0, duration = _f(rec.t[0]) if n else None, _input_duration(recording.t, rate)
    if consume:  # nothing reads the samples (now the phase) again: their pages go while the fits run
        from imunoise.analysis import _memory

        _memory.discard(rec.data, rec.t, rec.temp, recording.data, recording.t, recording.temp)
    doc = _document(res, prep, rec.channels, n, rate, options, prog, source=recording.source or "",
                    input_samples=len(recording), input_duration=duration, t0=t0, meta=recording.meta)
    prog(1.0, "done")
    return doc


def _input_duration(t, rate):
    return _f((t[-1] - t[0]) + 1.0 / rate) if len(t) else 0.0


def _document(res, prep, names, n, rate, options, prog, *, source, input_samples, input_duration, t0, meta) -> dict:
    """The ``imunoise.analysis/1`` document from the deviations ``res`` of the stretch the checks
    ``prep`` chose (``n`` samples): the fits, then the keys (the in-memory and the chunked path)."""
    from imunoise.analysis import __version__

    prog(0.6, "fitting the noise model")
    channels = {}
    for k, name in enumerate(names):
        channels[name] = _channel(name, res.channel(k), prep, n + 1, rate, options)
        prog(0.6 + 0.4 * (k + 1) / len(names), f"fitted {name}")
    doc = {
        "schema": SCHEMA,
        "source": source,
        "rate_hz": float(rate),
        "duration_s": float(n / rate),
        "samples": int(n),
        "confidence": CONFIDENCE,
        "input": {"samples": int(input_samples), "duration_s": input_duration},
        "stretch": {"first": int(prep.stretch[0]), "stop": int(prep.stretch[1]),
                    "t0": t0, "interpolated": int(prep.interpolated)},
        "checks": [c.as_dict() for c in prep.checks],
        "channels": channels,
        "model": "sigma^2(tau) = 3 Q^2/tau^2 + N^2/tau + (2 ln 2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2 (IEEE Std 952)",
        "software": {"name": "imunoise", "version": __version__},
        **_provenance(meta),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "options": {k: v for k, v in options.items() if k in ("channels", "trim_warmup", "taus", "max_tau_fraction")
                    and isinstance(v, (str, bool, int, float, list, tuple))},
    }
    prog(1.0, "done")
    return doc


def analyze_chunked(chunked, *, progress=None, spool_dir=None, **options) -> dict:
    """:func:`analyze` of a recording read in blocks (:func:`imunoise.analysis.io.chunks.open_chunks`),
    in bounded memory (issue #23): the data checks from sequential reads
    (:func:`imunoise.analysis.noise.chunked.prepare_chunked`), the overlapping Allan deviation with
    the phase in a spool file in ``spool_dir`` (:func:`imunoise.analysis.deviation.stream.stream_oadev`),
    then the same fits. The same document as :func:`analyze` of the whole recording: checks,
    counts and statuses equal, deviations, EDFs and intervals within 1e-12 relative (the sums of
    squares add their terms in another order). The options of :func:`analyze`.
    """
    from imunoise.analysis.deviation.stream import stream_oadev
    from imunoise.analysis.noise.chunked import prepare_chunked

    unknown = set(options) - OPTIONS
    if unknown:
        raise TypeError(f"analyze_chunked() got unknown option(s): {', '.join(sorted(unknown))}")
    prog = _Progress(progress)
    prog(0.0, "checking the data (reading the file in blocks)")
    prep = prepare_chunked(chunked, channels=options.get("channels"),
                           trim_warmup=bool(options.get("trim_warmup", False)), full_scale=options.get("full_scale"),
                           progress=lambda f, msg: prog(0.12 * f, msg))
    rate, n = prep.rate_hz, prep.n
    prog(0.15, f"Allan deviation of {len(prep.channels)} channel(s) x {n} samples, in blocks")
    pre = _prefetch(n + 1, rate, options)
    try:
        res = stream_oadev(prep.source(), rate, options.get("taus", "octave"), confidence=CONFIDENCE,
                           spool_dir=spool_dir, progress=lambda f, msg: prog(0.15 + 0.45 * f, msg),
                           means=prep.means)  # from the checks' read where the stretch is every row
    except ValueError as e:
        raise ImunoiseError(f"cannot compute the Allan deviation: {e}") from None
    finally:
        if pre is not None:
            pre.join()
    prep.finish()
    return _document(res, prep, prep.channels, n, rate, options, prog, source=prep.source_name or str(chunked.path),
                     input_samples=prep.input_samples, input_duration=_f(prep.input_duration_s), t0=prep.t0,
                     meta=prep.meta)


def _prefetch(n_phase: int, rate: float, options: dict):
    """A thread computing the fit's covariance between taus beside the Allan deviation (its
    kernels wait on memory more than they compute; :func:`imunoise.analysis.noise.fit.prefetch_covariance`),
    or None where the taus cannot be worked out here (the Allan deviation then says why)."""
    from imunoise.analysis.deviation.api import valid_factors
    from imunoise.analysis.noise.fit import MAX_TAU_FRACTION, prefetch_covariance

    try:
        m = valid_factors("oadev", n_phase, rate, options.get("taus", "octave"))
        frac = float(options.get("max_tau_fraction", MAX_TAU_FRACTION))
    except (TypeError, ValueError):
        return None  # the Allan deviation reports it
    if m.size < 3:
        return None

    def run():
        try:
            prefetch_covariance(m, n_phase, rate, frac)
        except Exception:  # noqa: BLE001 - only a head start; the fit computes and reports it itself
            pass

    t = threading.Thread(target=run, name="imunoise-covariance", daemon=True)
    t.start()
    return t


def _plain(v):
    """A JSON-safe copy of simple metadata (numbers, strings, lists and dicts of them), else None."""
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, dict):
        out = {str(k): _plain(x) for k, x in v.items()}
        return {k: x for k, x in out.items() if x is not None}
    if isinstance(v, (list, tuple)) and len(v) <= 64:
        return [_plain(x) for x in v]
    return None


def _provenance(meta: dict) -> dict:
    """Where the samples came from, for reports and export headers: the device and the run."""
    out = {}
    dev = _plain(meta.get("device"))
    if dev:
        out["device"] = dev
    run = {k: _plain(meta.get(k)) for k in ("run_id", "run_dir", "started", "stopped", "counters")}
    run = {k: v for k, v in run.items() if v is not None}
    if run:
        out["run"] = run
    return out


_SWITCH_INTERVAL_DEFAULT = __import__("sys").getswitchinterval()


class _WarmUp:
    """Imports the numeric modules and loads their compiled kernels in a helper thread.

    With the kernels compiled ahead of time (:mod:`imunoise.analysis._jit`) that is ~0.2 s of Python
    (the modules, scipy's LAPACK module for the fit, scipy.special); on numba's JIT ~0.5 s
    (numba's start-up, made cheaper by :mod:`imunoise.analysis._numba_start`: its BLAS probe without all
    of scipy.linalg, cache loads without its compiler's registries; ~20 kernels from numba's
    on-disk cache). None of it needs data. It overlaps the reading of the file (readers spend most of
    their time outside the GIL: Arrow decoding Parquet, numpy copying) and then the first numeric
    steps, which run in ``nogil`` kernels: the kernels are loaded in the order the pipeline needs
    them (checks, deviation, fit) and scipy.special, first needed for the confidence intervals,
    last. A kernel the pipeline reaches before the helper does is loaded by whichever thread comes
    first (numba serialises that under its compiler lock). The thread is always joined before
    :func:`analyze_path` returns; a failure in it is ignored (the real calls then do the work and
    raise whatever there is to raise).
    """

    # While the helper runs Python, a reader returning from a GIL-free call waits for it to
    # yield the GIL: up to the switch interval (5 ms by default) each time, and reading a
    # Parquet file makes about a hundred such calls. A short interval while both run bounds it.
    SWITCH_INTERVAL = 2e-4

    def __init__(self, preload: bool = True):
        import sys

        self._preload = preload  # analysis._numba_start (not while the caller imports scipy.linalg)
        # restored to the interpreter's own value (not the one found: several analyses may overlap)
        self._interval = _SWITCH_INTERVAL_DEFAULT
        sys.setswitchinterval(min(self._interval, self.SWITCH_INTERVAL))
        self.thread = threading.Thread(target=self._run, name="imunoise-warm-up", daemon=True)
        self.thread.start()

    def _run(self):
        import sys

        from imunoise.analysis import _jit, _numba_start

        try:
            # numba's BLAS and LAPACK without all of scipy.linalg (0.15-0.25 s), until the kernels are in
            # (the ahead-of-time build looks LAPACK up the same way, the first time the fit needs it)
            mine = self._preload and _numba_start.preload()
            try:
                if _jit.status() != "ahead-of-time":  # kernels built ahead of time need no numba at all
                    _numba_start.defer_registries()  # cached kernels loaded without numba's compiler set-up
                from imunoise.analysis.noise import _kernels as check_kernels
                from imunoise.analysis.noise import checks  # noqa: F401

                check_kernels.warm_up()  # the first kernel: numba's target starts here
                from imunoise.analysis.deviation import kernels as dev_kernels
                from imunoise.analysis.noise import fit

                dev_kernels.warm_up()
                fit.warm_up()  # its pseudo-inverse calls LAPACK
            finally:
                if mine:
                    _numba_start.release()
            from imunoise.analysis import chi2

            chi2.warm_up()
        except Exception:  # noqa: BLE001 - only a head start; the real calls report errors
            pass
        finally:
            sys.setswitchinterval(self._interval)

    def join(self):
        self.thread.join()


def analyze_path(path, format=None, *, progress=None, calibration=None, read_options=None, **options) -> dict:
    """Read a recording (any format ``imunoise.analysis.io.read`` knows), optionally calibrate, analyse.

    ``calibration`` is the path of a CAL.json (``imunoise.analysis.calibration.load``), applied with
    ``imunoise.analysis.calibration.apply`` before the analysis. ``read_options`` go to the reader (e.g.
    ``{"topic": "/imu0"}`` for a bag, the column map and units of ``generic-csv``); ``options`` to
    :func:`analyze`. With ``by_temperature={...}`` (the options of
    :func:`imunoise.analysis.thermal.analyze_by_temperature`) the result is ``imunoise.thermal/1``.
    ``memory_limit`` (bytes or a size such as ``"1G"``; default half the available memory,
    :mod:`imunoise.analysis.budget`): where the in-memory analysis would need more, a Parquet,
    ``.npy`` or imunoise CSV file is analysed in blocks (:func:`analyze_chunked`: the same
    document); ``"engine"`` in the result says which path ran and why.
    """
    from imunoise.analysis import io

    if progress is not None:
        progress(0.0, f"reading {path}")
    ropts = dict(read_options or {})
    if progress is not None:  # readers report their own progress over the first 5 %
        ropts.setdefault("progress", lambda f, msg: progress(0.05 * f, msg))
    warm = _WarmUp(preload=calibration is None)  # applying a calibration imports scipy.linalg
    try:
        return _analyze_path(path, format, io, ropts, progress, calibration, options)
    finally:
        warm.join()


def _chunked_path(path, format, io, ropts, options):
    """The recording read in blocks where the in-memory path would exceed the memory budget
    (``memory_limit``, :mod:`imunoise.analysis.budget`): ``(Chunked or None, engine note)``."""
    from imunoise.analysis import budget
    from imunoise.analysis.io.chunks import CHUNKED, open_chunks, size_of

    limit = budget.resolve(options.pop("memory_limit", None))
    note = {"memory_limit_bytes": int(limit)}
    fmt = format or io.detect(path)
    if fmt not in CHUNKED:
        return None, dict(note, path="in_memory", reason=f"{fmt} is read whole (the chunked path reads "
                                                         f"{', '.join(CHUNKED)})")
    opened = None
    if fmt == "parquet":  # its footer parsed once, for the budget and for the read (22 ms at 12 h, 200 Hz)
        from imunoise.analysis.io import parquet

        opened = parquet.open_file(path)
    rows, channels = size_of(path, fmt, opened=opened)
    need = budget.in_memory_bytes(rows, channels)
    note["in_memory_estimate_bytes"] = int(need)
    if need <= limit:
        if opened is not None:
            ropts["_opened"] = opened
        return None, dict(note, path="in_memory")
    opts = {k: v for k, v in ropts.items() if k != "progress"}
    if fmt == "rundir":  # in blocks only where its files follow each other in time, without options
        from imunoise.analysis.errors import InputError

        try:
            return open_chunks(path, fmt, **opts), dict(note, path="chunked", reason=(
                f"the in-memory analysis would need about {budget.describe(need)}, over the limit of "
                f"{budget.describe(limit)}: read in blocks"))
        except InputError as e:
            return None, dict(note, path="in_memory", reason=str(e))
    return open_chunks(path, fmt, **opts), dict(note, path="chunked", reason=(
        f"the in-memory analysis would need about {budget.describe(need)}, over the limit of "
        f"{budget.describe(limit)}: read in blocks"))


def _calibrated(chunked, calibration):
    """``chunked`` with each block corrected by the calibration file (row by row, as for the whole)."""
    import warnings

    from imunoise.analysis import calibration as cal
    from imunoise.analysis.io.chunks import Chunked

    c = cal.load(calibration)

    def from_row(row):
        for k, (pos, b) in enumerate(chunked.starting_at(row)):
            with warnings.catch_warnings():
                if k:  # a note (no temperature column, say) once, not once a block
                    warnings.simplefilter("ignore")
                yield pos, cal.apply(b, c)

    return Chunked.numbered(chunked.path, chunked.format, chunked.channels, chunked.rows, from_row)


def _analyze_path(path, format, io, ropts, progress, calibration, options):
    chunked, engine = _chunked_path(path, format, io, ropts, options)
    sub = None if progress is None else (lambda frac, msg: progress(0.05 + 0.95 * frac, msg))
    if chunked is not None:
        thermal = options.pop("by_temperature", None)
        doc = _analyze_blocks(chunked, calibration, thermal, engine, sub, options)
        if not doc.get("source"):
            doc["source"] = str(path)
    else:
        doc = _analyze_path_memory(path, format, io, ropts, sub, calibration, options)
    if calibration is not None:
        doc["calibration"] = str(calibration)
    doc["engine"] = engine
    return doc


def _analyze_blocks(chunked, calibration, thermal, engine, sub, options):
    """The analysis of a recording in blocks; again from its start where a run directory's data
    file turns out damaged past its footer in a column the first reads did not decode (the
    reader keeps that file's rows before the damage: :class:`imunoise.analysis.io._chunks_run.Damaged`)."""
    from imunoise.analysis.io._chunks_run import Damaged

    while True:
        blocks = chunked if calibration is None else _calibrated(chunked, calibration)
        try:
            if thermal is not None:  # per temperature, in blocks too (imunoise.thermal/1)
                from imunoise.analysis.thermal_blocks import analyze_by_temperature_blocks

                return analyze_by_temperature_blocks(blocks, memory_limit=engine["memory_limit_bytes"], progress=sub,
                                                     **thermal, **options)
            return analyze_chunked(blocks, progress=sub, **options)
        except Damaged as e:
            if e.reopen is None:
                raise
            chunked = e.reopen()


def _analyze_path_memory(path, format, io, ropts, sub, calibration, options):
    rec = io.read(path, format, **ropts)
    if calibration is not None:
        try:
            from imunoise.analysis import calibration as cal
            load, apply = cal.load, cal.apply
        except (ImportError, AttributeError):
            raise ImunoiseError(f"{calibration}: calibration is not available in this build (analysis.calibration)") from None
        rec = apply(rec, load(calibration))
    if not rec.source:
        rec.source = str(path)

    thermal = options.pop("by_temperature", None)
    if thermal is not None:  # per temperature (imunoise.thermal/1), the same options for each segment
        from imunoise.analysis.thermal import analyze_by_temperature

        return analyze_by_temperature(rec, progress=sub, **thermal, **options)
    # the recording is ours: its samples may become the phase (no second array of their size)
    return analyze(rec, progress=sub, _consume=True, **options)
