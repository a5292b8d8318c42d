"""Physical constants and the factors from the units devices and files use to SI.

Everything inside imunoise is SI (rad/s, m/s^2, s); readers, parsers and the acquisition config
convert at the edge with these factors (multiply a value in the unit by the factor to get SI).
The way back, SI to the units people read (deg/h, ug, ...), is :mod:`analysis.noise.units`.

Standard gravity g0 = 9.80665 m/s^2 exactly (3rd CGPM, 1901; ISO 80000-3), so 1 g = g0,
1 mg = 1e-3 g0, 1 ug = 1e-6 g0 (as datasheets use them; local gravity is a separate input).
"""

from __future__ import annotations

import math

#: standard gravity, m/s^2 per g
G0 = 9.80665
#: radians per degree
DEG = math.pi / 180.0
#: degrees per radian (SI -> deg; analysis.noise.units uses it for people)
DEG_PER_RAD = 180.0 / math.pi
#: seconds per hour
HOUR = 3600.0
#: sqrt(s) per sqrt(h), i.e. sqrt(HOUR): 1 /sqrt(Hz) = 1 sqrt(s) = 1/60 sqrt(h)
SQRT_HOUR = 60.0

#: angular rate unit -> factor to rad/s
GYRO_UNITS = {"rad/s": 1.0, "deg/s": DEG, "dps": DEG, "mrad/s": 1e-3, "deg/h": DEG / HOUR,
              "rpm": 2.0 * math.pi / 60.0, "rev/s": 2.0 * math.pi}
#: g-based acceleration unit -> factor to g (times the gravity used: G0, or a local value)
G_UNITS = {"g": 1.0, "mg": 1e-3, "ug": 1e-6}
#: acceleration unit -> factor to m/s^2 (the g-based ones with G0)
ACCEL_UNITS = {"m/s^2": 1.0, "m/s2": 1.0, **{u: f * G0 for u, f in G_UNITS.items()}}
#: time unit -> factor to s
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
