"""What routes get injected: a database session and the caller's token.

``WriteAccess`` guards every route that changes something: no token or an unknown/revoked one
is 401 (with ``WWW-Authenticate: Bearer``), a read-only token 403. ``ReadAccess`` is a no-op
unless ``IMUNOISE_AUTH=all``, when reads need a (read or write) token too.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Query
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from imunoise.service import db
from imunoise.service.config import settings
from imunoise.service.models import Token
from imunoise.service.schemas import ID_MAX, Error
from imunoise.service.security import lookup

#: an id in a path / an optional id in a query / a list offset (within the database's int range)
PathId = Annotated[int, Path(ge=1, le=ID_MAX)]
QueryId = Annotated[int | None, Query(ge=1, le=ID_MAX)]
Offset = Annotated[int, Query(ge=0, le=ID_MAX)]


async def get_session() -> AsyncIterator[Session]:
    # async, though the session is used by sync routes in the thread pool: making one connects to
    # nothing, and closing it hands its connection back to the pool. As a sync dependency FastAPI
    # ran each of the two in a thread of their own, and every such hop is a GIL hand-over between
    # the event loop and a worker thread: with read_access, four hops for one read, most of a
    # read's 10 ms under load (issue #22: p99 82 ms for five polling dashboards).
    s = db.session()
    try:
        yield s
    finally:
        s.close()


SessionDep = Annotated[Session, Depends(get_session)]
_bearer = HTTPBearer(auto_error=False, description="An API token from `imunoise token create --name NAME`.")
CredsDep = Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]


def _unauthorized(detail: str) -> HTTPException:
    return HTTPException(401, detail, headers={"WWW-Authenticate": "Bearer"})


def _token(session: Session, creds: HTTPAuthorizationCredentials | None) -> Token:
    if creds is None or not creds.credentials:
        raise _unauthorized("missing API token: send 'Authorization: Bearer TOKEN' (imunoise token create --name NAME)")
    tok = lookup(session, creds.credentials)
    if tok is None:
        raise _unauthorized("invalid, expired or revoked API token")
    return tok


def write_access(session: SessionDep, creds: CredsDep) -> Token:
    tok = _token(session, creds)
    if tok.scope != "write":
        raise HTTPException(403, f"token {tok.name!r} is read-only; this request changes data and needs a write token")
    if tok.agent is not None:
        raise HTTPException(403, f"token {tok.name!r} is agent {tok.agent!r}'s: it may register and write only that "
                                 "agent's devices and runs")
    return tok


def agent_access(session: SessionDep, creds: CredsDep) -> Token:
    """A write token: a lab-wide one, or an agent's (the route then checks it is that agent's)."""
    tok = _token(session, creds)
    if tok.scope != "write":
        raise HTTPException(403, f"token {tok.name!r} is read-only; this request changes data and needs a write token")
    return tok


def own_agent(tok: Token, agent: str | None, what: str) -> None:
    """403 unless ``tok`` may act for ``agent`` (its own agent's token, or a lab-wide write token)."""
    if tok.agent is not None and tok.agent != agent:
        owner = "belongs to no agent" if agent is None else f"is agent {agent!r}'s"
        raise HTTPException(403, f"token {tok.name!r} is agent {tok.agent!r}'s; {what} {owner}")


async def read_access(session: SessionDep, creds: CredsDep) -> Token | None:
    # async for the same reason: public reads (the default) touch nothing; with IMUNOISE_AUTH=all
    # the token is one indexed lookup, cheaper on the loop than a hop to a thread and back
    if settings.auth != "all":
        return None
    return _token(session, creds)


WriteAccess = Depends(write_access)
ReadAccess = Depends(read_access)
AgentToken = Annotated[Token, Depends(agent_access)]

#: the statuses the two guards can answer, declared once per router (every API router has ReadAccess;
#: its write routes WriteAccess): in /openapi.json beside each route's own
AUTH_RESPONSES = {
    401: {"model": Error, "description": "No token, or an unknown or revoked one (every write; reads too with "
                                         "IMUNOISE_AUTH=all)."},
    403: {"model": Error, "description": "A read-only token on a request that changes data, or an agent's token "
                                         "on another's devices and runs."},
}
