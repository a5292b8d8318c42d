"""``imunoise agent``: record on the IMU's own host and deliver the runs to the service (issue #20).

One device::

    imunoise agent --server https://lab:8000 --token imn_... --name chamber1 --spool /var/spool/imunoise \\
        --port /dev/ttyUSB0 --protocol vectornav --baud 921600 --device-name vn100-chamber1

Several: ``--config devices.toml`` (the file of ``imunoise acquire --config``; each device's
``name`` is its name in the lab, its run directories are the agent's own). The token is an
agent's (``imunoise token create --name chamber1 --agent chamber1``). Runs are started from the
service (``POST /api/v1/runs``, a schedule, the dashboard) on the agent's devices; the agent
records them in ``--spool`` and uploads them as they go (``imunoise.acquisition.agent``). It runs
until SIGINT/SIGTERM (recordings closed, what can be delivered in 5 s delivered; the rest on the
next start with the same spool).
"""

from __future__ import annotations

import signal

from imunoise.service.cli import finite_float


def register(sub) -> None:
    p = sub.add_parser("agent", help="record IMUs on this host for a remote imunoise service",
                       description="Record serial IMUs on this host for an imunoise service elsewhere: register the "
                                   "devices, take the service's runs, record them crash-safe into --spool and upload "
                                   "them, riding out network faults.")
    p.add_argument("--server", required=True, metavar="URL", help="the service, e.g. https://lab.example:8000")
    p.add_argument("--token", required=True, metavar="TOKEN",
                   help="an agent token (imunoise token create --name NAME --agent NAME)")
    p.add_argument("--name", required=True, metavar="NAME", help="this agent's name (letters, digits, . _ -)")
    p.add_argument("--spool", required=True, metavar="DIR", help="where runs are recorded until the service has them")
    p.add_argument("--config", metavar="devices.toml", help="several devices (as for imunoise acquire --config)")
    p.add_argument("--port", metavar="PATH", help="serial device (one device; with --protocol)")
    p.add_argument("--protocol", choices=("csv", "vectornav", "xsens", "mip", "mavlink"), help="frame format")
    p.add_argument("--baud", type=int, default=115200, metavar="B", help="line speed (default 115200)")
    p.add_argument("--rate", type=finite_float, metavar="HZ", help="the device's output rate (default: estimated)")
    p.add_argument("--device-name", metavar="D", help="the device's name in the lab (default: NAME-PORT)")
    p.add_argument("--ca", metavar="FILE", help="CA certificate(s) to verify an HTTPS server by (default: the "
                                                "system's store)")
    p.add_argument("--spool-max", metavar="BYTES", default=None,
                   help="stop the recordings when the spool holds this much the service has not confirmed (e.g. 20G)")
    p.add_argument("--keep", action="store_true", help="keep the data files once the service has a run")
    p.add_argument("--heartbeat", type=finite_float, default=2.0, metavar="S", help="heartbeat every S s (<= 5; 2)")
    p.set_defaults(run=run)


def _devices(args):
    import os

    from imunoise.acquisition import DeviceConfig

    if args.config:
        if args.port or args.protocol:
            raise ValueError("give --config or --port/--protocol, not both")
        from imunoise.acquisition.config import load_config

        devs = [s.device for s in load_config(args.config)]
        for d in devs:
            if not d.name:
                raise ValueError(f"{args.config}: every device needs a name (its name in the lab)")
        return devs
    missing = [f for f, v in (("--port", args.port), ("--protocol", args.protocol)) if not v]
    if missing:
        raise ValueError(f"agent needs {', '.join(missing)} (or --config devices.toml)")
    name = args.device_name or f"{args.name}-{os.path.basename(args.port)}"
    return [DeviceConfig(port=args.port, protocol=args.protocol, baud=args.baud, rate_hz=args.rate, name=name)]


def run(args) -> int:
    from imunoise.acquisition.agent import Agent
    from imunoise.analysis.budget import parse_size
    from imunoise.service.security import check_agent_name

    check_agent_name(args.name)
    if not args.server.startswith(("http://", "https://")):
        raise ValueError(f"--server {args.server}: give a URL, http://HOST:PORT or https://HOST:PORT")
    spool_max = parse_size(args.spool_max, "--spool-max") if args.spool_max is not None else None
    agent = Agent(args.server, args.token, args.name, args.spool, _devices(args), ca=args.ca, spool_max=spool_max,
                  keep=args.keep, heartbeat_s=args.heartbeat)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: agent.stop_event.set())
    return agent.run()
