"""``imunoise token create --name NAME`` (prints the token as its last line), ``list``, ``revoke``.

Tokens are shown once; the database keeps only their SHA-256.
"""

from __future__ import annotations

import sys

from imunoise.service.cli import finite_float


def register(sub) -> None:
    p = sub.add_parser(
        "token", help="create, list or revoke API tokens",
        description="Manage the service's API tokens in its database (IMUNOISE_DATABASE_URL). Writes to the API "
                    "(devices, runs, uploads, analyses, schedules) need a token, sent as `Authorization: Bearer "
                    "TOKEN`; the dashboard is read-only until one is entered with its \"API token\" button (a refused "
                    "change offers the button too). A token is printed once, "
                    "when created; the database keeps only its SHA-256.",
    )
    tsub = p.add_subparsers(dest="token_command", metavar="ACTION", required=True)
    c = tsub.add_parser("create", help="create a token and print it (last line)",
                        description="Create a token and print it as the last line of the output (shown only this once).")
    c.add_argument("--name", required=True, help="who or what uses it (a person, a script, a lab machine)")
    c.add_argument("--read-only", action="store_true", help="a token that can only read (writes get 403)")
    c.add_argument("--expires", type=finite_float, metavar="DAYS", default=None,
                   help="refuse the token (401) DAYS days from now (default: never)")
    c.add_argument("--agent", metavar="NAME", default=None,
                   help="a remote acquisition agent's token: it may register and write only the devices and runs of "
                        "agent NAME (anything else gets 403); give it to `imunoise agent --token`")
    c.set_defaults(run=run)
    ls = tsub.add_parser("list", help="list tokens (never their values)",
                         description="List the tokens: id, name, read-only or not, created, last used, revoked.")
    ls.set_defaults(run=run)
    r = tsub.add_parser("revoke", help="revoke a token by id or name",
                        description="Revoke a token (by id) or every token of a name; requests with it get 401 from then on.")
    r.add_argument("token", help="token id, or name (revokes every token of that name)")
    r.set_defaults(run=run)


def run(args) -> int:
    from sqlalchemy import or_, select

    from imunoise.service import db
    from imunoise.service.models import Token, utcnow
    from imunoise.service.security import create_token

    db.upgrade()
    with db.session_scope() as s:
        if args.token_command == "create":
            expires = None
            if args.expires is not None:
                import datetime as dt

                if not args.expires > 0:
                    raise ValueError(f"--expires {args.expires:g}: give a positive number of days")
                expires = utcnow() + dt.timedelta(days=args.expires)
            row, raw = create_token(s, args.name, "read" if args.read_only else "write", agent=args.agent,
                                    expires_at=expires)
            kind = f"agent {row.agent!r}'s" if row.agent else row.scope
            print(f"created {kind} token {row.id} ({row.name!r}); it is shown only now:", file=sys.stderr)
            print(raw)
        elif args.token_command == "list":
            for t in s.scalars(select(Token).order_by(Token.id)):
                expired = t.expires_at is not None and utcnow() >= t.expires_at
                state = "revoked" if t.revoked_at else "expired" if expired else "active"
                used = t.last_used_at.isoformat(timespec="seconds") if t.last_used_at else "never"
                agent = f"  agent {t.agent}" if t.agent else ""
                if t.expires_at is not None:
                    agent += f"  expires {t.expires_at.isoformat(timespec='seconds')}"
                print(f"{t.id:4d}  {t.prefix}...  {t.scope:5s}  {state:7s}  last used {used}  {t.name}{agent}")
        else:
            from imunoise.service.schemas import ID_MAX

            cond = Token.name == args.token
            if args.token.isascii() and args.token.isdigit() and int(args.token) <= ID_MAX:  # ids are 32-bit
                cond = or_(cond, Token.id == int(args.token))
            rows = s.scalars(select(Token).where(cond, Token.revoked_at.is_(None))).all()
            if not rows:
                raise ValueError(f"no active token {args.token!r}")
            for t in rows:
                t.revoked_at = utcnow()
            print(f"revoked {len(rows)} token(s)")
    return 0
