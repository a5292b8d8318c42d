"""Every request and response body of the HTTP API (pydantic v2), in one place.

Units are SI unless a field name says otherwise (``duration_s``, ``rate_hz``).
"""

from __future__ import annotations

import datetime as dt
import re
from typing import Annotated, Any, Literal

from pydantic import (AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, WithJsonSchema, field_validator,
                      model_validator)


def _not_bool(v):
    """pydantic's lax mode reads JSON true/false as 1/0 wherever a number is wanted (a run id
    ``true`` would name run 1); a number field of a request takes numbers (or their strings) only."""
    if isinstance(v, bool):
        raise ValueError("expected a number, not true/false")
    return v


def _int(**limits):
    """An int of a request within ``limits`` (ge, le, ...). The limits come before the validator:
    after it, pydantic writes them into the JSON schema as its own names (``"ge": 1``, which no
    JSON Schema validator knows) instead of ``minimum``/``maximum``."""
    return Annotated[int, Field(**limits), BeforeValidator(_not_bool)]


def _float(**limits):
    """A float of a request within ``limits`` (gt, le, ...), as :func:`_int`."""
    return Annotated[float, Field(**limits), BeforeValidator(_not_bool)]


ID_MAX = 2**31 - 1  # ids are 32-bit integers on every backend
IdIn = _int(ge=1, le=ID_MAX)
IntIn = Annotated[int, BeforeValidator(_not_bool)]
FloatIn = Annotated[float, BeforeValidator(_not_bool)]
Baud = _int(ge=50, le=20_000_000)
RateHz = _float(gt=0, le=1e6)
DurationS = _float(gt=0, le=14 * 86400)
State = Literal["queued", "running", "done", "failed"]
TERMS = ("Q", "N", "B", "K", "R")  # the IEEE Std 952 terms
_NAME = Field(min_length=1, max_length=200)


# -- what /openapi.json says of fields whose checks are the routes' (schema only, no validation) --
def _not_null(schema: dict) -> None:
    """A field of a PATCH body that may be left out but not set to null (the route answers 422):
    its JSON schema without the null branch."""
    branches = [b for b in schema.pop("anyOf", []) if b.get("type") != "null"]
    if len(branches) == 1:
        schema.update(branches[0])
    elif branches:
        schema["anyOf"] = branches
    schema.pop("default", None)


def _protocols(schema: dict, not_null: bool = False) -> None:
    """The protocols the recorder speaks, as an enum (routes/devices.check_protocol refuses any
    other with 422), where acquisition is installed."""
    if not_null:
        _not_null(schema)
    try:
        from imunoise.acquisition.protocols import PROTOCOLS
    except ImportError:
        return
    target = schema if "anyOf" not in schema else next(b for b in schema["anyOf"] if b.get("type") == "string")
    target["enum"] = list(PROTOCOLS)


def port_pattern() -> str:
    """What /openapi.json says of a device's port: an absolute path starting with one of the
    literal prefixes of IMUNOISE_SERIAL_PORTS (default ``/dev/*``: ``^/dev/``), without NUL; just
    ``^/`` where a pattern has a wildcard before its end. routes/devices.check_port also wants it
    normalised (no ``//``, ``.``, ``..``), which is left to its 422."""
    from imunoise.service.config import settings

    prefixes = []
    for pat in settings.serial_ports:
        head = re.split(r"[*?\[]", pat, maxsplit=1)[0]
        if pat not in (head, head + "*") or not head.startswith("/"):
            return "^/"
        prefixes.append(re.sub(r"([.^$|?*+()\[\]{}\\])", r"\\\1", head) + ("" if pat == head + "*" else "$"))
    if not prefixes:
        return "^/"
    return "^(?:" + "|".join(prefixes) + ")[^\\u0000]*$"


def _port(schema: dict, not_null: bool = False) -> None:
    if not_null:
        _not_null(schema)
    schema["pattern"] = port_pattern()


class Error(BaseModel):
    detail: str = Field(description="What is wrong, in one line.")


class ValidationIssue(BaseModel):
    """One problem with a request, as pydantic reports it (``RequestValidationError.errors()``)."""

    model_config = ConfigDict(extra="allow")  # pydantic may add keys (url, ...)
    type: str = Field(description="pydantic's error type: missing, int_parsing, extra_forbidden, json_invalid, ...")
    loc: list[str | int] = Field(description="Where: the part (path, query, header, body) and the field's path in it.")
    msg: str
    input: Any = Field(None, description="The value refused (NaN and infinities as the strings nan, inf).")
    ctx: dict[str, Any] | None = Field(None, description="The limit broken, where there is one ({\"ge\": 1}).")


class ValidationFailed(BaseModel):
    """The body of every 422 (service/main.py's handler of RequestValidationError, and a route's
    own 422 for a value it refuses): ``errors`` is there when the request does not match the
    schema (it may be empty), absent for a route's own check."""

    detail: str = Field(description="What is wrong, in one line (at most five problems, '; '-separated).")
    errors: list[ValidationIssue] = Field(default_factory=list,
                                          description="Every problem, field by field, when the request did not "
                                                      "match its schema; absent when a route refused a value.")


class Health(BaseModel):
    status: Literal["ok"]
    database: str = Field(description="Backend in use: sqlite or postgresql.")
    version: str
    queue: str = Field(description="'embedded' (worker processes of the service) or 'redis' (RQ workers).")
    engine: dict[str, bool] = Field(description="Which parts of the analysis engine are installed.")


class Created(BaseModel):
    id: int


class _Out(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class _In(BaseModel):
    """A request body: a field the route does not know is refused (422 naming it), not dropped
    (``"rate": 200`` for ``rate_hz`` left a device without its rate, with a 201)."""

    model_config = ConfigDict(extra="forbid")


# -- devices -----------------------------------------------------------------------------------
class DeviceBase(_In):
    port: str = Field(min_length=1, max_length=500, json_schema_extra=_port,
                      description="Serial port, e.g. /dev/serial/by-id/usb-... (an absolute, normalised path "
                                  "matching IMUNOISE_SERIAL_PORTS, default /dev/*).")
    protocol: str = Field(min_length=1, max_length=40, json_schema_extra=_protocols,
                          description="csv, vectornav, xsens, mip or mavlink.")
    baud: Baud = 115200
    rate_hz: RateHz | None = Field(None, description="Expected output rate.")
    model: str | None = Field(None, max_length=200)
    serial_number: str | None = Field(None, max_length=200)
    axes: dict[str, Any] | None = Field(None, description="Axis mapping, as the acquisition config takes it.")
    units: dict[str, Any] | None = Field(None, description="Units of the raw fields, as the acquisition config takes it.")
    options: dict[str, Any] | None = Field(None, description="Further acquisition options (fields of a CSV line, ...).")


class DeviceCreate(DeviceBase):
    name: str = _NAME


class DeviceUpdate(_In):
    name: str | None = Field(None, min_length=1, max_length=200, json_schema_extra=_not_null)
    port: str | None = Field(None, min_length=1, max_length=500,
                             json_schema_extra=lambda s: _port(s, True))
    protocol: str | None = Field(None, min_length=1, max_length=40, json_schema_extra=lambda s: _protocols(s, True))
    baud: Baud | None = Field(None, json_schema_extra=_not_null)
    rate_hz: RateHz | None = None
    model: str | None = Field(None, max_length=200)
    serial_number: str | None = Field(None, max_length=200)
    axes: dict[str, Any] | None = None
    units: dict[str, Any] | None = None
    options: dict[str, Any] | None = None


class DeviceStatus(BaseModel):
    connected: bool = Field(description="Port present (and, while recording, the device talking).")
    recording: bool
    port_present: bool = Field(True, description="The port's path exists now (a device unplugged: false).")
    state: str | None = Field(
        None, description="While recording, the recorder's state: connecting (the port absent or not yet opened; it "
                          "keeps trying), recording, reconnecting.")
    message: str | None = Field(None, description="What is wrong with the port, in one line, if anything.")
    run_id: int | None = None
    rate_hz: float | None = None
    counters: dict[str, Any] | None = None
    temperature: float | None = Field(None, description="degC, where the device reports it.")
    agent_online: bool | None = Field(None, description="A device on a remote agent: whether the agent was heard "
                                                        "from within the last 15 s (its heartbeat comes every 5 s).")
    spool_bytes: int | None = Field(None, description="A device on a remote agent: the bytes of recordings its agent "
                                                      "holds that the service does not have yet.")
    segments_pending: int | None = Field(None, description="A device on a remote agent: closed data files its agent "
                                                           "has still to upload.")


class DeviceLastRun(BaseModel):
    """The device's last recording that has ended: what its card shows while the device is idle."""

    id: int
    state: str = Field(description="done, failed or interrupted.")
    started_at: dt.datetime | None
    stopped_at: dt.datetime | None
    samples: int | None
    rate_hz: float | None = Field(description="The recorded data's rate.")
    duration_s: float | None
    counters: dict[str, Any] | None = Field(description="The recorder's counters at the end (frames_ok, ...).")
    temperature: float | None = Field(None, description="degC: the last the device reported (from the run's "
                                                        "manifest), where it reports one.")


class DeviceOut(DeviceBase, _Out):
    model_config = ConfigDict(from_attributes=True, extra="ignore")  # a response: DeviceBase's forbid is for requests
    id: int
    name: str
    created_at: dt.datetime
    status: DeviceStatus | None = None
    baseline_analysis_id: int | None = None
    last_run: DeviceLastRun | None = Field(None, description="Its last recording that has ended, if any.")
    agent: str | None = Field(None, description="The remote acquisition agent it is plugged into (issue #20), or "
                                                "null for the service's own ports.")
    agent_seen_at: dt.datetime | None = Field(None, description="When its agent was last heard from.")
    host: str | None = Field(None, description="Its agent's host name, as the agent reports it.")


# -- remote acquisition agents (issue #20) -------------------------------------------------------
AgentName = Annotated[str, Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")]


class AgentDevice(_In):
    name: str = Field(min_length=1, max_length=200, description="The device's name on the agent (unique in the lab).")
    port: str = Field(min_length=1, max_length=500, json_schema_extra=_port,
                      description="Its serial port on the agent's host (an absolute, normalised path matching "
                                  "IMUNOISE_SERIAL_PORTS, default /dev/*).")
    protocol: str = Field(min_length=1, max_length=40, json_schema_extra=_protocols)
    baud: Baud = 115200
    rate_hz: RateHz | None = None


class AgentRegister(_In):
    host: str | None = Field(None, max_length=200, description="The agent's host name.")
    devices: list[AgentDevice] = Field(max_length=64, description="The devices it records from.")


class AgentOut(BaseModel):
    agent: str
    devices: list[DeviceOut]


class AgentHeartbeat(_In):
    spool_bytes: IntIn = Field(0, ge=0, description="Bytes of runs it holds that the service has not confirmed.")
    segments_pending: IntIn = Field(0, ge=0, description="Closed data files still to upload.")
    recording: list[IdIn] = Field(default_factory=list, max_length=64, description="Runs it is recording now.")


class AgentCommand(BaseModel):
    action: Literal["start", "stop"]
    run_id: int
    device_id: int
    device: str = Field(description="The device's name on the agent.")
    duration_s: float | None = None


class AgentCommands(BaseModel):
    commands: list[AgentCommand]


class SegmentOut(BaseModel):
    run_id: int
    seq: int
    name: str
    sha256: str
    size_bytes: int
    duplicate: bool = Field(description="The same content had arrived before under this number (nothing stored again).")
    segments_received: int


class RunComplete(_In):
    segments: IntIn = Field(ge=0, le=10_000_000, description="How many data files the run has in all.")
    counters: dict[str, Any] = Field(default_factory=dict, description="The recorder's counters (frames_ok, "
                                     "checksum_errors, resyncs, samples_missing, reconnects, bytes, upload_retries).")
    manifest: dict[str, Any] = Field(default_factory=dict, description="The run's manifest.json as the agent wrote it.")
    state: Literal["done", "interrupted", "failed"] = Field("done", description="How the recording ended on the agent.")
    error: str | None = Field(None, max_length=2000)


#: the keyword options of an analysis a request may set, and what each takes: those of
#: ``imunoise.analysis.pipeline.analyze`` (its docstring; it raises TypeError for any other) and
#: ``read_options`` of ``analyze_path`` (the reader's options). Not ``calibration`` (a path the
#: pipeline opens: a path from a request must not reach the filesystem), nor ``path``, ``format``
#: or ``progress``, which the service sets. tests/service/test_units.py checks this against the
#: pipeline.
TAU_KEYWORDS = ("octave", "decade", "all", "log10", "log")  # analysis.deviation.taus.KEYWORDS
ANALYSIS_OPTIONS: dict[str, str] = {
    "channels": "a list of channel names or a comma-separated string of them",
    "trim_warmup": "true or false",
    "full_scale": "an object channel -> positive full scale (SI)",
    "taus": f"one of {', '.join(TAU_KEYWORDS)} or a list of positive taus in s",
    "max_tau_fraction": "a number in (0, 1]",
    "fit_lines": "true or false",
    "terms": "a non-empty list of Q, N, B, K, R",
    "read_options": "an object of the reader's options, e.g. {\"topic\": \"/imu0\"}",
    # the analysis by temperature (imunoise.thermal/1, issue #19) and its segmentation options,
    # those of imunoise.analysis.thermal.options_from
    "by_temperature": "true or false",
    "bins": "auto, plateaus or a bin width in degC (> 0)",
    "bin_width_c": "a number of degC > 0",
    "tolerance_c": "a number of degC > 0",
    "min_plateau_s": "a number of s > 0",
    "settle_s": "a number of s >= 0",
    "bias_degree": "an integer from 0 to 5",
    "compensate": "true or false",
}
#: the options that apply only with by_temperature true
THERMAL_OPTIONS = ("bins", "bin_width_c", "tolerance_c", "min_plateau_s", "settle_s", "bias_degree", "compensate")
_OPTION_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")


def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and x == x and abs(x) != float("inf")


def _option_ok(k: str, v: Any) -> bool:
    if k in ("trim_warmup", "fit_lines", "by_temperature", "compensate"):
        return isinstance(v, bool)
    if k == "bins":
        return v in ("auto", "plateaus") or (_is_num(v) and v > 0)
    if k in ("tolerance_c", "min_plateau_s", "bin_width_c"):
        return _is_num(v) and v > 0
    if k == "settle_s":
        return _is_num(v) and v >= 0
    if k == "bias_degree":  # JSON Schema's integer: 2 and 2.0 alike
        return _is_num(v) and float(v).is_integer() and 0 <= v <= 5
    if k == "channels":
        return (isinstance(v, str) and bool(v.strip())) or (
            isinstance(v, list) and bool(v) and all(isinstance(c, str) and c.strip() for c in v))
    if k == "full_scale":
        return isinstance(v, dict) and all(_is_num(x) and x > 0 for x in v.values())
    if k == "taus":
        return v in TAU_KEYWORDS if isinstance(v, str) else (
            isinstance(v, list) and bool(v) and all(_is_num(x) and x > 0 for x in v))
    if k == "max_tau_fraction":
        return _is_num(v) and 0 < v <= 1
    if k == "terms":
        return isinstance(v, list) and bool(v) and all(t in TERMS for t in v)
    if k == "read_options":
        return isinstance(v, dict) and all(isinstance(r, str) and _OPTION_KEY.match(r) and r != "progress" for r in v)
    return False


def _analysis_options(v: dict[str, Any] | None) -> dict[str, Any] | None:
    """Names and simple types of analysis options, checked when the request is made (not when the
    job runs, perhaps in the night): 422 naming the option and what is valid."""
    for k, x in (v or {}).items():
        if k not in ANALYSIS_OPTIONS:
            raise ValueError(f"not an analysis option: {k[:64]!r}; valid options: {', '.join(ANALYSIS_OPTIONS)}")
        if not _option_ok(k, x):
            raise ValueError(f"analysis option {k!r} must be {ANALYSIS_OPTIONS[k]}, not {_short(x)}")
    for k in THERMAL_OPTIONS:
        if k in (v or {}) and (v or {}).get("by_temperature") is not True:
            raise ValueError(f"analysis option {k!r} segments an analysis by temperature: it needs by_temperature true")
    return v


def _short(x: Any) -> str:
    r = repr(x)
    return r if len(r) <= 60 else r[:57] + "..."


#: the options of an analysis, wherever a request gives them (an analysis, a run that is analysed
#: when it ends, a schedule)
_POSITIVE = {"type": "number", "exclusiveMinimum": 0}
_NON_BLANK = {"type": "string", "pattern": r"\S"}
#: what /openapi.json says _option_ok takes, option by option (tests/service/test_openapi_truth.py
#: checks the two against each other)
OPTIONS_SCHEMA: dict[str, Any] = {
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "channels": {"anyOf": [_NON_BLANK, {"type": "array", "minItems": 1, "items": _NON_BLANK}]},
        "trim_warmup": {"type": "boolean"},
        "full_scale": {"type": "object", "additionalProperties": _POSITIVE},
        "taus": {"anyOf": [{"enum": list(TAU_KEYWORDS)}, {"type": "array", "minItems": 1, "items": _POSITIVE}]},
        "max_tau_fraction": {"type": "number", "exclusiveMinimum": 0, "maximum": 1},
        "fit_lines": {"type": "boolean"},
        "terms": {"type": "array", "minItems": 1, "items": {"enum": list(TERMS)}},
        "read_options": {"type": "object", "propertyNames": {"pattern": _OPTION_KEY.pattern, "not": {"const": "progress"}},
                         "description": "The reader's options (each format's in docs/readers.md); a name the reader "
                                        "does not take is a 422 naming the ones it takes."},
        "by_temperature": {"type": "boolean", "description": "Analyse per temperature segment (imunoise.thermal/1: "
                                                             "plateaus of a step profile or bins of a ramp)."},
        "bins": {"anyOf": [{"enum": ["auto", "plateaus"]}, _POSITIVE],
                 "description": "auto (default), plateaus, or the width of a ramp's bins in degC."},
        "bin_width_c": {**_POSITIVE, "description": "The width of a ramp's bins, degC (default 5), however the "
                                                    "bins are chosen."},
        "tolerance_c": {**_POSITIVE, "description": "A plateau stays within +- this, degC (default 0.5)."},
        "min_plateau_s": {**_POSITIVE, "description": "The shortest plateau kept, s (default 1200)."},
        "settle_s": {"type": "number", "minimum": 0, "description": "Dropped at each plateau's start, s (default 300)."},
        "bias_degree": {"type": "integer", "minimum": 0, "maximum": 5,
                        "description": "Degree of the bias(T) polynomial (default min(2, segments - 1))."},
        "compensate": {"type": "boolean", "description": "Also analyse the whole run with the bias(T) subtracted "
                                                         "(default true)."},
    },
    "dependentSchemas": {k: {"required": ["by_temperature"], "properties": {"by_temperature": {"const": True}}}
                         for k in THERMAL_OPTIONS},
}
AnalysisOptions = Annotated[dict[str, Any], AfterValidator(_analysis_options), WithJsonSchema(OPTIONS_SCHEMA)]


# -- runs --------------------------------------------------------------------------------------
Target = _float(gt=0, lt=1)
Channel = Literal["gx", "gy", "gz", "ax", "ay", "az"]


def _unique_not_null(schema: dict) -> None:
    _not_null(schema)
    schema["uniqueItems"] = True


def _stop_when_schema(schema: dict) -> None:
    """What /openapi.json says of a stop rule beyond its fields: at least one term target."""
    schema["anyOf"] = [{"required": [t]} for t in TERMS]


class StopWhen(_In):
    """Stop the recording once every listed term is known to its target precision: the relative
    half-width ``rel = (hi - lo) / (2 value)`` of its 95 % interval in the live analysis (issue #18).
    A field left out is not part of the rule (null is refused: leave it out instead)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra=_stop_when_schema)
    Q: Target = Field(None, description="Target rel of the quantization noise Q.", json_schema_extra=_not_null)
    N: Target = Field(None, description="Target rel of the white noise N (ARW / VRW).", json_schema_extra=_not_null)
    B: Target = Field(None, description="Target rel of the bias instability B.", json_schema_extra=_not_null)
    K: Target = Field(None, description="Target rel of the random walk K (RRW / AcRW).", json_schema_extra=_not_null)
    R: Target = Field(None, description="Target rel of the rate ramp R.", json_schema_extra=_not_null)
    channels: list[Channel] = Field(None, min_length=1, max_length=6, json_schema_extra=_unique_not_null,
                                    description="Channels the rule applies to; default every channel recorded.")
    min_duration_s: DurationS = Field(None, description="Never stop before this much has been recorded.",
                                      json_schema_extra=_not_null)

    @field_validator("channels")
    @classmethod
    def _unique(cls, v):
        if v is not None and len(set(v)) != len(v):
            raise ValueError("a channel is listed twice")
        return v

    @model_validator(mode="after")
    def _a_term(self):
        if not any(getattr(self, t) is not None for t in TERMS):
            raise ValueError("a stop rule needs at least one term target (Q, N, B, K or R)")
        return self

    def rule(self) -> dict[str, Any]:
        """The rule as stored: only the fields given."""
        return self.model_dump(exclude_none=True)


class RunStart(_In):
    device_id: IdIn
    duration_s: DurationS | None = Field(None, description="Stop after this long; none = until stopped. With "
                                                           "stop_when: the longest the run may take.")
    analyse: bool = Field(False, strict=True, description="Queue an analysis when the recording ends.")
    options: AnalysisOptions = Field(default_factory=dict, description="Options of that analysis.")
    stop_when: StopWhen | None = Field(None, description="Stop by itself once these terms are known well enough "
                                                         "(live analysis; GET /api/v1/runs/{id}/live).")


class RunOut(_Out):
    id: int
    device_id: int | None
    kind: Literal["upload", "recording"]
    state: str = Field(description="recording, done, failed or interrupted (the service stopped mid-run); for a "
                                   "device on a remote agent also pending (the agent has not started it yet) and "
                                   "uploading (recorded, data files still on their way).")
    filename: str | None
    format: str | None
    size_bytes: int | None
    samples: int | None
    rate_hz: float | None
    duration_s: float | None
    requested_duration_s: float | None
    channels: list[Any] | None
    counters: dict[str, Any] | None
    read_options: dict[str, Any] | None = Field(
        None, description="The reader's options an upload was read with (e.g. {\"gyro_unit\": \"deg/s\"}); "
                          "every analysis of the run reads the file with them.")
    error: str | None
    created_at: dt.datetime
    started_at: dt.datetime | None
    stopped_at: dt.datetime | None
    stop_when: dict[str, Any] | None = Field(None, description="The run's stop rule, if it has one.")
    stop_reason: Literal["target_reached", "duration", "stopped", "failed"] | None = Field(
        None, description="Why a recording ended: its stop rule met, its duration_s, a stop request (or the "
                          "service shutting down), or a failure; null while recording, for uploads and for runs "
                          "interrupted by a service that died.")
    stop_rel: dict[str, Any] | None = Field(
        None, description="For target_reached: the rel of each listed term per channel when the rule was met.")


class LiveTerm(BaseModel):
    model_config = ConfigDict(extra="allow")
    value: float | None
    lo: float | None
    hi: float | None
    unit: str | None = None
    status: str | None = Field(None, description="estimated, weak, upper_limit or not_fitted (as imunoise.analysis/1).")
    reason: str | None = None


class LiveChannel(BaseModel):
    model_config = ConfigDict(extra="allow")
    tau: list[float | None] = Field(description="Averaging times, s.")
    adev: list[float | None] = Field(description="Overlapping Allan deviation (SI: rad/s, m/s^2).")
    lo: list[float | None] = Field(description="Lower end of the 95 % band.")
    hi: list[float | None] = Field(description="Upper end of the 95 % band.")
    terms: dict[str, LiveTerm] = Field(description="Q, N, B, K, R with their 95 % intervals (SI units).")


class LiveState(BaseModel):
    """A recording's live analysis (GET /api/v1/runs/{id}/live)."""

    model_config = ConfigDict(extra="allow")
    run_id: int
    state: str = Field(description="The run's state (recording, or how it ended).")
    elapsed_s: float | None = Field(description="Seconds since the recording started, at updated_at.")
    samples: int = Field(description="Samples analysed.")
    updated_at: str | None = Field(description="When the live analysis was refreshed (ISO 8601, UTC); null before "
                                               "the first refresh.")
    channels: dict[str, LiveChannel]
    plan: dict[str, Any] | None = Field(description="imunoise.plan/1 for the run's targets (its stop rule's, else the "
                                                    "planner's defaults), with estimated_end.")
    stop_when: dict[str, Any] | None = Field(description="The stop rule with met, rel (per channel and term), feasible "
                                                         "and reason; null without one.")


# -- analyses ----------------------------------------------------------------------------------
class AnalysisCreate(_In):
    run_id: IdIn
    options: AnalysisOptions = Field(
        default_factory=dict,
        description="Keyword options of the analysis: " + "; ".join(f"{k}: {w}" for k, w in ANALYSIS_OPTIONS.items()) + ".")


class AnalysisSummary(_Out):
    id: int
    run_id: int
    state: State
    progress: float = Field(ge=0, le=1)
    message: str | None
    error: str | None
    attempts: int
    worker: str | None = Field(description="host:pid of the process running (or that ran) it.")
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None


class AnalysisOut(AnalysisSummary):
    result: dict[str, Any] | None = Field(description="The imunoise.analysis/1 JSON once done (imunoise.thermal/1 for "
                                                      "an analysis with the option by_temperature).")


# -- schedules ---------------------------------------------------------------------------------
class ScheduleBase(_In):
    name: str = _NAME
    device_id: IdIn
    cron: str | None = Field(
        None, max_length=100,
        description="Crontab 'min hour dom mon dow' (e.g. '0 22 * * *'), or six fields with seconds first.",
    )
    at: str | None = Field(None, pattern=r"^([01]?\d|2[0-3]):[0-5]\d$", description="Shorthand: every day at HH:MM.")
    timezone: str | None = Field(None, max_length=64, description="IANA time zone; default the service's.")
    duration_s: DurationS = Field(description="How long to record.")
    analyse: bool = Field(True, strict=True)  # strict: true or false, not 0/1 or "yes" (as the schema says)
    enabled: bool = Field(True, strict=True)
    options: AnalysisOptions = Field(default_factory=dict, description="Options of the analysis.")
    stop_when: StopWhen | None = Field(None, description="Each run stops by itself once these terms are known "
                                                         "well enough; duration_s is then its longest.")


class ScheduleCreate(ScheduleBase):
    pass


class ScheduleUpdate(_In):
    name: str | None = Field(None, min_length=1, max_length=200, json_schema_extra=_not_null)
    cron: str | None = Field(None, max_length=100)
    at: str | None = Field(None, pattern=r"^([01]?\d|2[0-3]):[0-5]\d$")
    timezone: str | None = Field(None, max_length=64)
    duration_s: DurationS | None = Field(None, json_schema_extra=_not_null)
    analyse: bool | None = Field(None, strict=True, json_schema_extra=_not_null)
    enabled: bool | None = Field(None, strict=True, json_schema_extra=_not_null)
    options: AnalysisOptions | None = None
    stop_when: StopWhen | None = Field(None, description="The runs' stop rule; null removes it.")


class ScheduleRunOut(_Out):
    id: int
    schedule_id: int
    state: str = Field(description="recording, analysing, done or failed.")
    fired_at: dt.datetime
    finished_at: dt.datetime | None
    run_id: int | None
    analysis_id: int | None
    error: str | None


class ScheduleOut(_Out):
    id: int
    name: str
    device_id: int
    cron: str
    timezone: str | None
    duration_s: float
    analyse: bool
    enabled: bool
    options: dict[str, Any] | None
    stop_when: dict[str, Any] | None = None
    created_at: dt.datetime
    next_run_at: dt.datetime | None = None
    last: ScheduleRunOut | None = None


# -- baselines ---------------------------------------------------------------------------------


class BaselineSet(_In):
    analysis_id: IdIn
    thresholds: dict[str, FloatIn] = Field(
        default_factory=dict,
        json_schema_extra={"propertyNames": {"enum": [*TERMS, "default"]},  # as _terms below checks
                           "additionalProperties": {"type": "number", "exclusiveMinimum": 0, "exclusiveMaximum": 1e6}},
        description="Largest accepted relative change per term (Q, N, B, K, R) or 'default'; e.g. {'N': 0.1}.",
    )

    @field_validator("thresholds")
    @classmethod
    def _terms(cls, v: dict[str, float]) -> dict[str, float]:
        for k, x in v.items():
            if k not in TERMS and k != "default":
                raise ValueError(f"unknown term {k!r}; thresholds take {', '.join(TERMS)} or 'default'")
            if not (0 < x < 1e6):
                raise ValueError(f"threshold of {k} must be a positive relative change, not {x}")
        return v


class BaselineOut(_Out):
    id: int
    device_id: int
    analysis_id: int
    thresholds: dict[str, float]
    created_at: dt.datetime


class TermChange(BaseModel):
    value: float | None
    baseline: float | None
    unit: str | None
    change: float | None = Field(description="value / baseline - 1.")
    threshold: float
    overlap: bool | None = Field(description="The two 95 % intervals overlap.")
    status: Literal["pass", "fail", "bounded", "missing", "n/a"] = Field(
        description="pass/fail: |change| within/beyond the threshold; bounded: the new analysis has only a 95 % upper "
                    "limit, within the threshold above the baseline value (a pass); missing: the baseline has a value "
                    "and the new analysis none (a failure); n/a: the baseline has no value to compare with.")
    reason: str | None = Field(None, description="Why a term is bounded, missing or n/a.")


class Comparison(BaseModel):
    analysis_id: int
    baseline_analysis_id: int
    device_id: int | None
    passed: bool | None = Field(
        description="True: at least one term compared and none failed or is missing; False: a term failed or is "
                    "missing; null: inconclusive, nothing could be compared (see reason).")
    reason: str = Field(description="The verdict in one line (which terms failed, or why it is inconclusive).")
    compared: int = Field(description="How many terms had a value on both sides and were compared.")
    failed: list[str] = Field(description="'channel.term' of each term that failed or is missing.")
    missing: list[str] = Field(description="'channel.term' of each term the baseline has and the new analysis lacks.")
    channels: dict[str, dict[str, TermChange]]
