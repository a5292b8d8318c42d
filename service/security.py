"""API tokens and path safety.

Tokens are ``imn_`` + 32 random bytes (URL-safe base64) from :mod:`secrets`. Only the SHA-256
of a token is stored: with 256 bits of entropy there is nothing to guess, so a slow password hash
(bcrypt, argon2) would add latency to every request without adding security. Comparison happens
by an indexed lookup of the hash, so its time does not depend on how much of a token is right.
"""

from __future__ import annotations

import hashlib
import re
import secrets
import unicodedata
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from imunoise.service.models import Token, utcnow

PREFIX = "imn_"
SCOPES = ("write", "read")


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8", "surrogatepass")).hexdigest()


#: an agent's name: what its devices and tokens are keyed by (host names, lab names)
AGENT_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")


def check_agent_name(name: str) -> str:
    if not isinstance(name, str) or not AGENT_NAME.match(name):
        raise ValueError(f"an agent name is 1 to 100 letters, digits, '.', '_' or '-', starting with a letter or "
                         f"digit, not {str(name)[:60]!r}")
    return name


def create_token(session: Session, name: str, scope: str = "write", agent: str | None = None,
                 expires_at=None) -> tuple[Token, str]:
    """Store a new token; return the row and the token itself (shown once, never stored). With
    ``agent``, a token that may register and write only that agent's devices and runs; with
    ``expires_at`` (an aware datetime), one refused from then on."""
    name = name.strip()
    if not name or len(name) > 100:
        raise ValueError("a token needs a name of 1 to 100 characters")
    if scope not in SCOPES:
        raise ValueError(f"unknown token scope {scope!r}; choose one of {', '.join(SCOPES)}")
    if agent is not None:
        check_agent_name(agent)
        if scope != "write":
            raise ValueError("an agent's token writes (its devices and runs): it cannot be read-only")
    raw = PREFIX + secrets.token_urlsafe(32)
    row = Token(name=name, prefix=raw[:10], hash=hash_token(raw), scope=scope, agent=agent, expires_at=expires_at)
    session.add(row)
    session.flush()
    return row, raw


def lookup(session: Session, raw: str) -> Token | None:
    """The live (not revoked, not expired) token with this value, or None."""
    tok = session.scalar(select(Token).where(Token.hash == hash_token(raw)))
    if tok is None or tok.revoked_at is not None:
        return None
    now = utcnow()
    if tok.expires_at is not None and now >= tok.expires_at:
        return None
    if tok.last_used_at is None or (now - tok.last_used_at).total_seconds() > 60:
        tok.last_used_at = now  # coarse, so 50 concurrent readers do not all write
        session.commit()
    return tok


_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def safe_filename(name: str | None, default: str = "upload.bin") -> str:
    """A file name that is safe to join under a directory we chose.

    Keeps the last path component only (both ``/`` and ``\\`` count as separators), ASCII letters,
    digits, ``.``, ``_`` and ``-``; no leading dots (no hidden files, no ``..``); at most 120
    characters with the extension kept. ``safe_filename("../../etc/passwd") == "passwd"``.
    """
    name = unicodedata.normalize("NFKD", name or "").encode("ascii", "ignore").decode()
    name = re.split(r"[/\\]", name)[-1]
    name = _UNSAFE.sub("_", name).lstrip(".")
    if len(name) > 120:
        stem, dot, ext = name.rpartition(".")
        name = (stem[: 120 - len(ext) - 1] + "." + ext) if dot and len(ext) <= 16 else name[:120]
    return name if name.strip("._-") else default


def inside(base: Path, *parts: str) -> Path:
    """``base / parts`` resolved, refusing anything that escapes ``base`` (symlinks included)."""
    base = base.resolve()
    p = base.joinpath(*parts).resolve()
    if p != base and base not in p.parents:
        raise ValueError("path escapes the data directory")
    return p
