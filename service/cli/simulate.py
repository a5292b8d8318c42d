"""``imunoise simulate``: write a simulated static IMU recording, its truth beside it.

    imunoise simulate OUT [--duration S] [--rate HZ] [--format F] [--seed N] [--preset NAME]
                          [--gyro-N X] [--accel-K X] ... [--set gz.B=1e-5] [--noise-only]
                          [--temperature C | --warmup START,END,TAU] [--gravity-axis z]
    imunoise simulate --serial PROTOCOL [...]   (a simulated serial IMU on a pty: acquisition's)

The recording is written in any format the writers write (``--format`` or OUT's extension:
.csv imunoise CSV, .parquet, .npy, .npz; ``euroc`` writes OUT/mav0/imu0/data.csv;
``generic-csv``), the truth (noise terms in SI, the deterministic terms, the seed) as
``OUT.truth.json``. Noise-term overrides are SI: ``--gyro-N`` rad/s/sqrt(Hz), ``--gyro-B`` rad/s,
``--gyro-K`` rad/s^2/sqrt(Hz), ``--gyro-Q`` rad, ``--gyro-R`` rad/s^2; ``--accel-*`` the same with
m/s in place of rad.

This writes a static recording (the IMU lying still, for the noise analysis). For a calibration
recording (rests joined by hand-like rotations, a tumble test, the Ferraris protocol, a turntable)
with its poses, rotations and truth files, use ``imunoise calibrate simulate OUT --protocol ...``.
"""

from __future__ import annotations

import importlib
import importlib.util

import math

from imunoise.analysis._args import seed
from imunoise.service.cli import finite_float

TERMS = "QNBKR"
_TERM_HELP = {
    "gyro": {"Q": "rad", "N": "rad/s/sqrt(Hz)", "B": "rad/s", "K": "rad/s^2/sqrt(Hz)", "R": "rad/s^2"},
    "accel": {"Q": "m/s", "N": "m/s^2/sqrt(Hz)", "B": "m/s^2", "K": "m/s^3/sqrt(Hz)", "R": "m/s^3"},
}


def _simserial():
    """acquisition.simserial if it exists (acquisition's module), else None."""
    try:
        if importlib.util.find_spec("imunoise.acquisition") is None or importlib.util.find_spec("imunoise.acquisition.simserial") is None:
            return None
    except (ImportError, ValueError):
        return None
    try:
        return importlib.import_module("imunoise.acquisition.simserial")
    except ImportError:
        return None


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="write a simulated static IMU recording with known noise terms (or stream one on a serial pty); "
             "calibration recordings with motion: 'imunoise calibrate simulate'",
        description="Write a simulated static IMU recording (the IMU lying still, for the noise analysis) through the "
                    "full sensor model of the seed paper (Eq. 11-12: bias, scale, misalignment, g-sensitivity, "
                    "temperature) with the IEEE Std 952 noise terms of a preset or given here (SI: --gyro-N "
                    "rad/s/sqrt(Hz), --gyro-B rad/s, --gyro-K rad/s^2/sqrt(Hz), --gyro-Q rad, --gyro-R rad/s^2, "
                    "--accel-* the same with m/s in place of rad), and the truth as OUT.truth.json. Or, with --serial, "
                    "stream a simulated IMU on a pseudo-terminal in one of acquisition's protocols.",
        epilog="This writes a static recording (the IMU lying still, for the noise analysis). For a calibration "
               "recording with motion (rests joined by rotations: --protocol hand, tumble, ferraris, turntable), "
               "with its poses, rotations and truth files, use: imunoise calibrate simulate OUT --protocol ... "
               "(see imunoise calibrate simulate --help).",
    )
    p.add_argument("out", nargs="?", metavar="OUT", help="output file (or directory for --format euroc)")
    p.add_argument("--duration", type=finite_float, default=None, metavar="S", help="length, s (default 3600)")
    p.add_argument("--rate", type=finite_float, default=200.0, metavar="HZ", help="sample rate, Hz (default 200)")
    p.add_argument("--format", default=None, metavar="F",
                   help="csv, parquet, npy, npz, euroc, generic-csv (default: from OUT's extension; .txt is csv)")
    p.add_argument("--seed", type=seed, default=None, help="random seed (default: a random one, kept in the truth)")
    p.add_argument("--preset", default="bmi088", metavar="NAME",
                   help="sensor preset: bmi088 (consumer MEMS), adis16448 (EuRoC), adis16405, stim300 (tactical), "
                        "white (default bmi088)")
    p.add_argument("--model-file", default=None, metavar="JSON",
                   help="the sensor model as JSON instead of a preset: an ImuModel dict, or a truth file "
                        "(OUT.truth.json) whose model is simulated again, noise_per_degC included")
    for sensor in ("gyro", "accel"):
        for t in TERMS:
            p.add_argument(f"--{sensor}-{t}", type=finite_float, default=None, metavar="X", dest=f"{sensor}_{t}",
                           help=f"{sensor} {t} on all three axes, {_TERM_HELP[sensor][t]}")
    p.add_argument("--set", action="append", default=[], metavar="CH.T=X",
                   help="one channel's term, e.g. --set gz.B=1e-5 (SI; repeatable)")
    p.add_argument("--noise-only", action="store_true",
                   help="no deterministic errors (bias, scale, misalignment, g-sensitivity, temperature)")
    p.add_argument("--gravity-axis", default=None, help="sensor axis pointing up: x, y, z, -x, -y, -z (default z)")
    p.add_argument("--temperature", type=finite_float, default=None, metavar="C",
                   help="constant sensor temperature, degC (adds a temp column)")
    p.add_argument("--warmup", default=None, metavar="START,END,TAU",
                   help="exponential warm-up of the temperature: degC, degC, s (adds a temp column)")
    p.add_argument("--temperature-steps", default=None, metavar="C,C,...",
                   help="a thermal-chamber step profile, degC (e.g. -20,0,25,50,70): each held --step-duration, "
                        "linear ramps of --ramp between them; the bias follows the model's T dT (adds a temp "
                        "column; --duration defaults to the whole profile)")
    p.add_argument("--step-duration", type=finite_float, default=7200.0, metavar="S", help="each step's hold, s (7200)")
    p.add_argument("--ramp", type=finite_float, default=1800.0, metavar="S", help="ramp between steps, s (1800)")
    p.add_argument("--temperature-ramp", default=None, metavar="START,END",
                   help="a slow linear ramp of the temperature over the whole run, degC (adds a temp column)")
    p.add_argument("--earth-rate", type=finite_float, default=None, metavar="LAT",
                   help="add the Earth's rotation at this latitude, deg")
    # The --serial options belong to acquisition.simserial; importing it (and the acquisition package)
    # costs ~30 ms, which every other subcommand would pay at parser build time. They are added
    # when this subparser is first used (parsing or help), see _LazySerial.
    p.__class__ = _lazy_serial_class(type(p))
    p.set_defaults(run=run)


class _NotGiven:
    """The default of a serial-only option, standing in for it until :func:`run`: an option given
    on the command line (even with its default value) replaces it, so "given" is told apart from
    "left at its default". :func:`_serial_only_given` puts the default itself back."""

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value

    def __repr__(self) -> str:
        return repr(self.value)


#: dest -> option string of the options only the serial simulator reads (its group "serial simulator (--serial)")
_SERIAL_ONLY: dict[str, str] = {}


def _add_serial_arguments(p) -> None:
    mod = _simserial()
    if mod is not None:
        before = set(map(id, p._actions))
        mod.add_arguments(p)
        for action in p._actions:  # what simserial added, but --serial itself (the options shared are skipped by it)
            if id(action) in before or "--serial" in action.option_strings or not action.option_strings:
                continue
            _SERIAL_ONLY[action.dest] = max(action.option_strings, key=len)
            action.default = _NotGiven(action.default)
    else:
        p.add_argument("--serial", metavar="PROTOCOL", default=None,
                       help="stream on a pseudo-terminal in this protocol (needs the acquisition package)")


def _lazy_serial_class(base):
    """A subclass of the parser's class that adds the serial options before its first use."""

    class _LazySerial(base):
        _serial_added = False

        def _with_serial(self):
            if not self._serial_added:
                self._serial_added = True
                _add_serial_arguments(self)

        def parse_known_args(self, *a, **kw):
            self._with_serial()
            return super().parse_known_args(*a, **kw)

        def format_help(self):
            self._with_serial()
            return super().format_help()

        def format_usage(self):
            self._with_serial()
            return super().format_usage()

    return _LazySerial


def _model(args):
    from imunoise.analysis.simulate import ImuModel, SensorModel, preset

    m = _model_file(args.model_file) if args.model_file else preset(args.preset)
    if args.noise_only:
        m = ImuModel(gyro=SensorModel(noise=m.gyro.noise, lsb=m.gyro.lsb, range=m.gyro.range),
                     accel=SensorModel(noise=m.accel.noise, lsb=m.accel.lsb, range=m.accel.range),
                     T_ref=m.T_ref, name=m.name + " (noise only)", source=m.source)
    changed = False
    for sensor in ("gyro", "accel"):
        over = {t: getattr(args, f"{sensor}_{t}") for t in TERMS if getattr(args, f"{sensor}_{t}") is not None}
        if over:
            m = m.with_noise(sensor, **over)
            changed = True
    sets = [_parse_set(item) for item in args.set]
    for chans, term, at_c, slope, val in sets:  # the values first (at T_ref, or at a temperature below)
        if slope or at_c is not None:
            continue
        for ch in chans:
            m = _with_term(m, ch, term, val)
            changed = True
    slopes = {}
    for chans, term, at_c, slope, val in sets:
        if slope:
            for ch in chans:
                slopes[(ch, term)] = val
    if slopes:
        m = _with_slopes(m, slopes)
        changed = True
    for chans, term, at_c, slope, val in sets:  # "the term is X at C degC": the value at T_ref follows from the slope
        if at_c is None:
            continue
        for ch in chans:
            base = val - slopes.get((ch, term), 0.0) * (at_c - m.T_ref)
            if base < 0:
                raise ValueError(f"--set {ch}.{term}@{at_c:g}={val:g} with a slope of {slopes[(ch, term)]:g} per degC "
                                 f"makes {term} negative ({base:g}) at the model's reference {m.T_ref:g} degC")
            m = _with_term(m, ch, term, base)
            changed = True
    if changed:
        m.name += " (modified)"
    return m


_CHANNELS = ("gx", "gy", "gz", "ax", "ay", "az")
_SENSORS = {"gyro": ("gx", "gy", "gz"), "accel": ("ax", "ay", "az")}


def _model_file(path: str):
    """An ImuModel from a JSON file: the model itself or a truth file holding it (ValueError: one line)."""
    import json

    from imunoise.analysis.simulate import ImuModel

    try:
        with open(path) as fh:
            d = json.load(fh)
    except OSError as e:
        raise ValueError(f"--model-file {path}: {e.strerror or e}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"--model-file {path}: not JSON ({e.msg} at line {e.lineno})") from None
    if isinstance(d, dict) and isinstance(d.get("model"), dict):
        d = d["model"]
    if not isinstance(d, dict) or not ("gyro" in d or "accel" in d):
        raise ValueError(f"--model-file {path}: expected an ImuModel (gyro, accel, T_ref) or a truth file with one")
    try:
        return ImuModel.from_dict(d)
    except (TypeError, ValueError) as e:
        raise ValueError(f"--model-file {path}: {e}") from None


def _parse_set(item: str):
    """``CH.T=X`` (the term at the model's T_ref), ``CH.T@C=X`` (the term at C degC),
    ``CH.T/degC=X`` (its temperature slope, SI unit per degC); CH a channel gx..az, or gyro / accel
    for all three axes. Returns (channels, term, at_c or None, is_slope, value)."""
    bad = ValueError(f"--set: expected CH.T=X, CH.T@C=X or CH.T/degC=X (CH gx..az, gyro or accel; T one of "
                     f"Q N B K R), like gz.B=1e-5 or gx.N/degC=4e-7, got {item!r}")
    try:
        key, val = item.split("=", 1)
        ch, term = key.strip().split(".", 1)
        val = float(val)
    except ValueError:
        raise bad from None
    ch, term = ch.strip().lower(), term.strip()
    at_c, slope = None, False
    if term.lower().endswith("/degc"):
        term, slope = term[:-5], True
    elif "@" in term:
        term, at = term.split("@", 1)
        try:
            at_c = float(at.lower().removesuffix("degc").removesuffix("c"))
        except ValueError:
            raise bad from None
    term = term.strip().upper()
    chans = _SENSORS.get(ch) or ((ch,) if ch in _CHANNELS else None)
    if chans is None or term not in TERMS or len(term) != 1 or not math.isfinite(val) or (at_c is not None and not math.isfinite(at_c)):
        raise bad
    if not slope and val < 0:
        raise ValueError(f"--set {item}: a noise term cannot be negative")
    return chans, term, at_c, slope, val


def _with_term(m, ch, term, val):
    from dataclasses import replace

    from imunoise.analysis.simulate import NoiseTerms

    sensor = "gyro" if ch[0] == "g" else "accel"
    sm = getattr(m, sensor)
    axes = list(sm.noise)
    j = "xyz".index(ch[1])
    axes[j] = NoiseTerms(**{**axes[j].as_dict(), term: val})
    return replace(m, **{sensor: replace(sm, noise=tuple(axes))})


def _with_slopes(m, slopes: dict):
    from dataclasses import replace

    for sensor in ("gyro", "accel"):
        sm = getattr(m, sensor)
        axes = [dict(a) for a in sm.noise_per_degC]
        for (ch, term), v in slopes.items():
            if (ch[0] == "g") == (sensor == "gyro"):
                axes["xyz".index(ch[1])][term] = v
        m = replace(m, **{sensor: replace(sm, noise_per_degC=tuple(axes))})
    return m


def _check_thermal_noise(m, temps) -> None:
    """A slope that makes a term negative inside the profile's range is refused (the model would
    clip it at 0, which is not what was asked for)."""
    lo, hi = float(min(temps)), float(max(temps))
    for sensor, chans in _SENSORS.items():
        sm = getattr(m, sensor)
        for j, ch in enumerate(chans):
            for T in (lo, hi):
                for term, v in sm.noise_at(j, T - m.T_ref).items():
                    if sm.noise_per_degC[j].get(term) and v <= 0 and sm.noise[j].as_dict()[term] > 0:
                        raise ValueError(f"{ch}.{term} reaches 0 at {T:g} degC with its slope of "
                                         f"{sm.noise_per_degC[j][term]:g} per degC (from {sm.noise[j].as_dict()[term]:g} "
                                         f"at {m.T_ref:g} degC): choose a smaller slope or a narrower profile")


def _profile(args):
    """The piecewise-linear temperature of --temperature-steps or --temperature-ramp, as
    ``(knot times s or None, knot temperatures degC, JSON description)`` (None times: the two
    knots of a ramp at the run's start and end), or None."""
    given = [f for f, v in (("--temperature", args.temperature), ("--warmup", args.warmup),
                            ("--temperature-steps", args.temperature_steps),
                            ("--temperature-ramp", args.temperature_ramp)) if v is not None]
    if len(given) > 1:
        raise ValueError(f"give one temperature: {' and '.join(given)} both set one")
    if args.temperature_steps is not None:
        try:
            steps = [finite_float(x) for x in args.temperature_steps.split(",") if x.strip()]
        except ValueError:
            raise ValueError(f"--temperature-steps: expected degC values like -20,0,25, got {args.temperature_steps!r}") from None
        if len(steps) < 1:
            raise ValueError("--temperature-steps: give at least one temperature")
        hold, ramp = float(args.step_duration), float(args.ramp)
        if not hold > 0 or not ramp >= 0:
            raise ValueError("--step-duration must be > 0 s and --ramp >= 0 s")
        knots_t, knots_T = [0.0], [steps[0]]
        for k, T in enumerate(steps):
            if k:
                knots_t.append(knots_t[-1] + ramp)
                knots_T.append(T)
            knots_t.append(knots_t[-1] + hold)
            knots_T.append(T)
        return knots_t, knots_T, {"kind": "steps", "steps_c": steps, "step_duration_s": hold, "ramp_s": ramp}
    if args.temperature_ramp is not None:
        try:
            a, b = (finite_float(x) for x in args.temperature_ramp.split(","))
        except ValueError:
            raise ValueError(f"--temperature-ramp: expected START,END in degC, got {args.temperature_ramp!r}") from None
        return None, [a, b], {"kind": "ramp", "start_c": a, "end_c": b}
    return None


def _temperature(args):
    if args.warmup:
        try:
            start, end, tau = (finite_float(x) for x in args.warmup.split(","))
        except ValueError:
            raise ValueError(f"--warmup: expected START,END,TAU (degC, degC, s), got {args.warmup!r}") from None
        if tau <= 0:
            raise ValueError("--warmup: TAU must be > 0 s")
        return {"start": start, "end": end, "tau_s": tau}
    return args.temperature


def _serial_only_given(args) -> list[str]:
    """The serial-only options given on the command line; the others get their defaults back."""
    given = []
    for dest, flag in _SERIAL_ONLY.items():
        if not hasattr(args, dest):
            continue
        v = getattr(args, dest)
        if isinstance(v, _NotGiven):
            setattr(args, dest, v.value)
        else:
            given.append(flag)
    return given


def _file_only_given(args) -> list[str]:
    """The options of writing a recording that were given: the serial simulator uses none of them."""
    flags = [("out", "OUT"), ("format", "--format"), ("set", "--set"), ("noise_only", "--noise-only"),
             ("model_file", "--model-file"),
             ("gravity_axis", "--gravity-axis"), ("warmup", "--warmup"), ("earth_rate", "--earth-rate"),
             ("temperature_steps", "--temperature-steps"), ("temperature_ramp", "--temperature-ramp")]
    flags += [(f"{sensor}_{t}", f"--{sensor}-{t}") for sensor in ("gyro", "accel") for t in TERMS]
    def given(v):  # by identity: --earth-rate 0 is given (0.0 == False)
        return not (v is None or v is False or (isinstance(v, list) and not v))

    return [flag for dest, flag in flags if given(getattr(args, dest, None))]


def run(args) -> int:
    import json
    import sys
    import time
    from pathlib import Path

    serial_only = _serial_only_given(args)
    if getattr(args, "serial", None):
        mod = _simserial()
        if mod is None:
            raise ValueError("--serial needs the serial simulator (acquisition.simserial), which is not installed "
                             "in this version; write a file instead: imunoise simulate OUT")
        file_only = _file_only_given(args)
        if file_only:
            raise ValueError(f"{', '.join(file_only)} appl{'ies' if len(file_only) == 1 else 'y'} to writing a "
                             "recording (OUT); --serial streams the preset's model as it is (choose it with "
                             "--preset)")
        if getattr(args, "model", None) in (None, "bmi088") and args.preset != "bmi088":
            args.model = args.preset  # --preset chooses the serial simulator's model too
        if getattr(args, "temperature", None) is None:
            args.temperature = 25.0
        return int(mod.run_from_args(args) or 0)
    if serial_only:
        raise ValueError(f"{', '.join(serial_only)} need{'s' if len(serial_only) == 1 else ''} --serial PROTOCOL "
                         f"({'it is an option' if len(serial_only) == 1 else 'they are options'} of the serial "
                         "simulator; writing a recording to OUT does not use "
                         f"{'it' if len(serial_only) == 1 else 'them'})")
    if not args.out:
        raise ValueError("simulate: give OUT (the file to write) or --serial PROTOCOL")
    if args.gravity_axis is None:  # None in the parser, so that --serial can tell it was given
        args.gravity_axis = "z"

    import numpy as np

    import imunoise.analysis.io as aio
    from imunoise.analysis.simulate import static_recording
    from imunoise.analysis.types import CHANNELS

    profile = _profile(args)
    if args.duration is not None:
        duration = float(args.duration)
    else:  # a step profile's own length, else an hour
        duration = profile[0][-1] if profile and profile[0] else 3600.0
    if not duration > 0:
        raise ValueError(f"--duration must be > 0 s, got {duration:g}")
    if not args.rate > 0:
        raise ValueError(f"--rate must be > 0 Hz, got {args.rate:g}")
    seed = args.seed if args.seed is not None else int(np.random.SeedSequence().entropy % (2**31))
    model = _model(args)
    out = Path(args.out)
    fmt = args.format
    if fmt is not None and fmt not in aio.FORMATS:
        raise ValueError(f"--format: unknown format {fmt!r}; writable: {', '.join(aio.WRITABLE)}")
    if fmt is None:
        ext = out.suffix.lower()
        if ext not in (".csv", ".txt") and ext not in aio.EXTENSIONS:
            raise ValueError(f"{out}: cannot tell the format from the extension {ext!r}; "
                             f"give --format ({', '.join(aio.WRITABLE)})")
    temperature = _temperature(args)
    if profile is not None:
        knots_t = np.asarray(profile[0] if profile[0] else [0.0, duration], dtype=float)
        knots_T = np.asarray(profile[1], dtype=float)

        def chamber_profile(t):
            return np.interp(t, knots_t, knots_T)

        temperature = chamber_profile
    if model.gyro.thermal_noise or model.accel.thermal_noise:
        if temperature is None:
            raise ValueError("--set CH.T/degC makes a noise term follow the temperature: give one (--temperature-steps, "
                             "--temperature-ramp, --warmup or --temperature)")
        if profile is not None:
            span = profile[1]
        elif isinstance(temperature, dict):
            span = [temperature["start"], temperature["end"]]
        else:
            span = [float(temperature)]
        _check_thermal_noise(model, span)
    n = int(round(duration * args.rate))
    t0 = time.perf_counter()
    print(f"imunoise: simulating {n} samples ({duration:g} s at {args.rate:g} Hz, preset {model.name}, seed {seed})",
          file=sys.stderr, flush=True)
    rec = static_recording(duration, args.rate, model, seed=seed, gravity_axis=args.gravity_axis,
                           temperature=temperature, earth_rate_latitude_deg=args.earth_rate)
    t1 = time.perf_counter()
    print(f"imunoise: generated in {t1 - t0:.1f} s; writing {out}", file=sys.stderr, flush=True)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    written = aio.write(rec, out, fmt)
    truth_path = Path(str(out) + ".truth.json")
    truth = dict(rec.meta["truth"])
    truth["file"] = str(written)
    truth["format"] = fmt or aio.detect(written) if written.exists() else fmt
    truth["preset"] = None if args.model_file else args.preset
    if profile is not None:
        from imunoise.analysis.simulate import truth_at_temperatures

        # the truth at each temperature of the profile: the mean at rest (the model's T dT) and the
        # noise terms (with --set CH.T/degC they follow the temperature)
        temps = profile[2].get("steps_c") or profile[1]
        per_t = truth_at_temperatures(model, truth, temps, args.rate)
        thermal_noise = model.gyro.thermal_noise or model.accel.thermal_noise
        truth["thermal"] = {
            "profile": profile[2],
            "expected_mean": [{"temp_c": r["temp_c"], **r["mean"]} for r in per_t],
            "per_temperature": per_t,
            "noise_per_degC": {c: truth["channels"][c].get("terms_per_degC") for c in CHANNELS
                               if truth["channels"][c].get("terms_per_degC")},
            "note": ("the noise terms follow the temperature: term(T) = term(T_ref) + slope (T - T_ref), per channel in "
                     "noise_per_degC; per_temperature gives them at each step" if thermal_noise else
                     "the noise terms do not depend on temperature (no --set CH.T/degC given)"),
        }
    with open(truth_path, "w") as fh:
        json.dump(truth, fh, indent=1)
        fh.write("\n")
    t2 = time.perf_counter()
    print(f"wrote {written} ({n} samples, {duration:g} s at {args.rate:g} Hz) and {truth_path} "
          f"(generate {t1 - t0:.1f} s, write {t2 - t1:.1f} s)")
    return 0
