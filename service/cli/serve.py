"""``imunoise serve [--host H] [--port P]``: the HTTP service (FastAPI under uvicorn).

Migrates the database, then serves the API under /api/v1, the OpenAPI schema at /openapi.json,
its pages at /docs and /redoc (assets from the package: no internet needed) and the dashboard at /. Configuration comes from IMUNOISE_* variables (service/config.py).
"""

from __future__ import annotations

import os


def register(sub) -> None:
    p = sub.add_parser(
        "serve", help="run the HTTP service (API, dashboard, jobs, schedules)",
        description="Run the lab service: the REST API under /api/v1, the dashboard at /, the API's documentation "
                    "at /docs and /redoc, the analysis jobs (in this process, or on `imunoise worker`s when "
                    "IMUNOISE_BROKER_URL names a Redis), the recorders of the serial devices and the scheduled runs. "
                    "The database (IMUNOISE_DATABASE_URL, default SQLite in IMUNOISE_DATA_DIR, ./data) is migrated "
                    "first. Writes need a token (`imunoise token create --name NAME`); reads too with IMUNOISE_AUTH=all. "
                    "Every setting is an IMUNOISE_* environment variable (docs/service.md).",
    )
    p.add_argument("--host", default=None, help="bind address (default IMUNOISE_HOST or 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="port (default IMUNOISE_PORT or 8000; when it is taken, give another here or in IMUNOISE_PORT)")
    p.add_argument("--ssl-certfile", metavar="FILE", default=None,
                   help="serve HTTPS with this certificate (PEM; with --ssl-keyfile), e.g. for remote agents")
    p.add_argument("--ssl-keyfile", metavar="FILE", default=None, help="the certificate's private key (PEM)")
    p.set_defaults(run=run)


def check_port(host: str, port: int) -> None:
    """A one-line error for a port in use, or no port at all, before anything starts."""
    import socket

    if not 1 <= port <= 65535:  # getaddrinfo wraps 99999 round; uvicorn's bind then raises a traceback
        raise ValueError(f"cannot listen on {host}:{port}: not a port number (1 to 65535)")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as e:
        raise OSError(f"cannot listen on {host}:{port}: {e.strerror}") from None
    fam, _, _, _, addr = infos[0]
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as e:
            import errno

            hint = ""
            if e.errno == errno.EADDRINUSE:  # "Address already in use" alone does not say what to do
                hint = (f"; another program (or another imunoise) listens there: stop it, or choose another port "
                        f"with --port N or IMUNOISE_PORT=N (e.g. --port {port + 1})")
            raise OSError(f"cannot listen on {host}:{port}: {e.strerror}{hint}") from None


def serve(host: str, port: int, ssl_certfile: str | None = None, ssl_keyfile: str | None = None) -> None:
    import uvicorn

    from imunoise.service.config import settings
    from imunoise.service.main import create_app

    if (ssl_certfile is None) != (ssl_keyfile is None):
        raise ValueError("HTTPS needs both --ssl-certfile and --ssl-keyfile")
    for flag, f in (("--ssl-certfile", ssl_certfile), ("--ssl-keyfile", ssl_keyfile)):
        if f is not None and not os.path.isfile(f):
            raise ValueError(f"{flag} {f}: no such file")
    if ssl_certfile is not None:  # a bad pair fails here in one line, not in uvicorn's start-up
        import ssl

        try:
            ssl.create_default_context(ssl.Purpose.CLIENT_AUTH).load_cert_chain(ssl_certfile, ssl_keyfile)
        except (ssl.SSLError, OSError) as e:
            raise ValueError(f"--ssl-certfile {ssl_certfile} / --ssl-keyfile {ssl_keyfile}: {e}") from None
    check_port(host, port)
    app = create_app()
    quiet_gc()
    uvicorn.run(app, host=host, port=port, log_level=settings.log_level.lower(),
                timeout_graceful_shutdown=10, ssl_certfile=ssl_certfile, ssl_keyfile=ssl_keyfile)


def quiet_gc() -> None:
    """Keep the garbage collector's pauses out of the API's latency (issue #22): the modules and
    the app built at start never become garbage, so they are frozen out of every collection, and
    collections run less often. Measured with bench service_load (50 polling dashboards, 2 cores):
    with analyses running the slowest requests took 150-240 ms, p99 42-165 ms; with this, 32-59
    ms and 24-43 ms."""
    import gc

    gc.collect()
    gc.freeze()
    gc.set_threshold(20_000, 20, 20)


def run(args) -> int:
    from imunoise.service.config import settings

    serve(args.host or settings.host, settings.port if args.port is None else args.port,
          args.ssl_certfile, args.ssl_keyfile)
    return 0
