"""Access checks shared by the REST endpoints, the WebSockets and the viser proxy.

A token is looked for in the ``token`` query parameter, the ``X-Snake-Token`` header, an
``Authorization: Bearer`` header, or the ``snake_console_token`` cookie that the page gets when
it is opened with a valid ``?token=`` (the viser iframe's WebSocket carries no query string, so
it relies on the cookie). Browsers also send an ``Origin`` header: a request from another
origin is refused whatever the token, so a web page elsewhere cannot drive the robot through a
console on loopback.
"""

from __future__ import annotations

import hmac
from urllib.parse import urlsplit

from fastapi import HTTPException
from starlette.requests import HTTPConnection

from .settings import ConsoleSettings

TOKEN_COOKIE = "snake_console_token"
TOKEN_HEADER = "x-snake-token"


def supplied_token(conn: HTTPConnection) -> str | None:
    """The token the request carries, if any."""
    token = conn.query_params.get("token") or conn.headers.get(TOKEN_HEADER)
    if token:
        return token
    auth = conn.headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return auth[7:].strip()
    return conn.cookies.get(TOKEN_COOKIE)


def token_ok(settings: ConsoleSettings, conn: HTTPConnection) -> bool:
    """True when no token is required or the request carries the right one."""
    if not settings.requires_token:
        return True
    given = supplied_token(conn)
    return given is not None and settings.token is not None and hmac.compare_digest(
        given.encode(), settings.token.encode())


def origin_ok(conn: HTTPConnection) -> bool:
    """True when the request has no ``Origin`` (not a browser) or one matching its ``Host``."""
    origin = conn.headers.get("origin")
    if origin is None:
        return True
    host = conn.headers.get("host")
    if host is None or origin == "null":
        return False
    return urlsplit(origin).netloc.lower() == host.lower()


def check_write(settings: ConsoleSettings, conn: HTTPConnection) -> None:
    """Raise 403 for a cross-origin request and 401 for a missing or wrong token."""
    if not origin_ok(conn):
        raise HTTPException(status_code=403, detail="cross-origin request refused")
    if not token_ok(settings, conn):
        raise HTTPException(status_code=401, detail="missing or wrong access token")
