"""Baselines: compare a new analysis term by term with a device's reference analysis.

For each channel and IEEE Std 952 term (Q, N, B, K, R) the change is ``value / baseline - 1``;
a term fails when ``|change|`` exceeds its threshold. The default thresholds follow how well
each term can be estimated from one overnight run (issue #3's accuracy targets): N, the white
noise density, is known to a few percent, so a 15 % change is a real change; B and K carry
wide intervals (tens of percent), so they fail only beyond 50 %; Q and R are rarely well
determined and fail beyond 100 %. Whether the two 95 % intervals overlap is reported beside the
verdict.

Each term's ``status``:

- ``pass`` / ``fail``: both sides have a value; the change is within / beyond the threshold;
- ``bounded``: the baseline has a value and the new analysis only a 95 % upper limit (common for
  Q and R), and that limit is within the threshold above the baseline value: the term cannot have
  grown beyond it, a pass;
- ``missing``: the baseline has a value and the new analysis has none (its fit failed, the term
  is only an upper limit above the threshold, the channel was not analysed): a failure, since what
  the baseline pinned down can no longer be checked;
- ``n/a``: the baseline has no value (or zero) for the term: there is nothing to compare with.

The verdict ``passed`` is False when any term failed or is missing, True when at least one term
was compared and none failed, and None (inconclusive) when nothing could be compared at all; the
``reason`` says which, in one line.
"""

from __future__ import annotations

from typing import Any

DEFAULT_THRESHOLDS = {"Q": 1.0, "N": 0.15, "B": 0.5, "K": 0.5, "R": 1.0}
TERMS = tuple(DEFAULT_THRESHOLDS)


def thresholds_of(custom: dict[str, float] | None) -> dict[str, float]:
    t = dict(DEFAULT_THRESHOLDS)
    custom = dict(custom or {})
    if "default" in custom:
        d = float(custom.pop("default"))
        t = {k: d for k in t}
    t.update({k: float(v) for k, v in custom.items()})
    return t


def _num(x) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else None


def _lacks(tn: dict, channel_present: bool) -> str:
    """Why the new analysis has no value for a term (for the term's ``reason``)."""
    if not channel_present:
        return "the channel is not in the new analysis"
    if not tn:
        return "the term is not in the new analysis"
    why = tn.get("status") or "no value"
    if tn.get("reason"):
        why += f": {' '.join(str(tn['reason']).split())[:200]}"
    return f"the new analysis has no value ({why})"


def compare(result: dict[str, Any], baseline: dict[str, Any], thresholds: dict[str, float] | None) -> dict:
    """Per channel and term: value, baseline, change, threshold, overlap, status (and, for n/a and
    missing, the reason); plus the verdict ``passed`` (True, False, or None when nothing was
    compared), its ``reason``, the ``failed`` and ``missing`` terms and how many were ``compared``."""
    th = thresholds_of(thresholds)
    channels: dict[str, dict[str, dict]] = {}
    failed: list[str] = []
    missing: list[str] = []
    compared = 0
    new_ch, base_ch = result.get("channels") or {}, baseline.get("channels") or {}
    for ch in list(new_ch) + [c for c in base_ch if c not in new_ch]:
        if ch not in base_ch:
            continue  # the baseline has nothing for this channel
        present = ch in new_ch
        terms_new = ((new_ch.get(ch) or {}).get("terms") or {}) if present else {}
        terms_base = (base_ch[ch] or {}).get("terms") or {}
        out = {}
        for term in TERMS:
            tn, tb = terms_new.get(term) or {}, terms_base.get(term) or {}
            v, b = _num(tn.get("value")), _num(tb.get("value"))
            lo_n, hi_n, lo_b, hi_b = (_num(tn.get("lo")), _num(tn.get("hi")), _num(tb.get("lo")), _num(tb.get("hi")))
            overlap = (lo_n <= hi_b and lo_b <= hi_n) if None not in (lo_n, hi_n, lo_b, hi_b) else None
            change, reason = None, None
            if b is None:
                status, reason = "n/a", "the baseline has no value for this term"
            elif v is None and hi_n is not None and tn.get("status") == "upper_limit" and b > 0 \
                    and hi_n <= b * (1.0 + th[term]):
                status = "bounded"
                reason = f"the new analysis has only an upper limit, {hi_n:.4g}, within the threshold above the baseline"
                compared += 1
            elif v is None:
                status, reason = "missing", _lacks(tn, present)
            elif b == 0.0:
                status, reason = "n/a", "the baseline value is 0: no relative change"
            else:
                change = v / b - 1.0
                status = "pass" if abs(change) <= th[term] else "fail"
                compared += 1
            if status in ("fail", "missing"):
                failed.append(f"{ch}.{term}")
            if status == "missing":
                missing.append(f"{ch}.{term}")
            out[term] = {"value": v, "baseline": b, "unit": tn.get("unit") or tb.get("unit"), "change": change,
                         "threshold": th[term], "overlap": overlap, "status": status, "reason": reason}
        channels[ch] = out
    if failed:
        passed = False
        beyond = [x for x in failed if x not in missing]
        parts = []
        if beyond:
            parts.append(f"{', '.join(beyond)} changed beyond the threshold")
        if missing:
            parts.append(f"{', '.join(missing)} {'has' if len(missing) == 1 else 'have'} no value in the new analysis"
                         " but had one in the baseline")
        reason = "; ".join(parts)
    elif compared == 0:
        passed = None
        if not set(new_ch) & set(base_ch):
            reason = "inconclusive: the two analyses share no channel"
        else:
            reason = "inconclusive: no term has a value in both analyses, nothing was compared"
    else:
        passed = True
        reason = f"{compared} term(s) compared, none changed beyond its threshold"
    return {"passed": passed, "reason": reason, "compared": compared, "failed": failed, "missing": missing,
            "channels": channels}
