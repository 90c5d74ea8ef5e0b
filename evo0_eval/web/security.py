"""Access token (--lan), per-session CSRF tokens and the response headers.

- With a token, every request must carry it: `?token=` once (it is moved into an HttpOnly
  SameSite=Strict cookie and the URL is redirected without it), the cookie after that, or
  `Authorization: Bearer TOKEN` for scripts. Anything else is 401.
- Every browser gets a random session id cookie; a form's CSRF token is an HMAC of it under
  the server's secret, so a page from elsewhere cannot forge one. The JSON API accepts only
  `application/json` bodies, which a cross-site form cannot send without a CORS preflight,
  and this server answers no preflight.
- Every response carries a strict Content-Security-Policy (`default-src 'self'`, no inline
  script or style), so the page makes no request outside this server.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from urllib.parse import urlencode

SESSION_COOKIE = "evo0_sid"
TOKEN_COOKIE = "evo0_token"
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
    "frame-ancestors 'none'"
)
HEADERS = {
    "content-security-policy": CSP,
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",  # the token must never leave in a Referer
    "x-frame-options": "DENY",
    "cache-control": "no-store",
}


class Guard:
    """The server's secrets: the optional access token and the CSRF key."""

    def __init__(self, token: str | None = None):
        self.token = token
        self._key = secrets.token_bytes(32)

    def csrf_for(self, sid: str) -> str:
        return hmac.new(self._key, sid.encode("utf-8", "replace"), hashlib.sha256).hexdigest()

    def csrf_ok(self, sid: str | None, supplied: object) -> bool:
        return bool(
            sid and isinstance(supplied, str) and supplied and same(self.csrf_for(sid), supplied)
        )

    def token_ok(self, supplied: str | None) -> bool:
        return self.token is None or bool(supplied and same(self.token, supplied))


def same(expected: str, supplied: str) -> bool:
    """Constant-time equality of a secret and what a client sent. Compared as UTF-8 bytes:
    `hmac.compare_digest` raises on a non-ASCII str, and a client's bytes must get a 401 or
    403, never a 500 (lone surrogates from a bad %-escape are replaced, not raised)."""
    return hmac.compare_digest(expected.encode(), supplied.encode("utf-8", "replace"))


def bearer(header: str | None) -> str | None:
    if header and header.lower().startswith("bearer "):
        return header[7:].strip()
    return None


def install(app, guard: Guard) -> None:
    """Add the token check, session cookie and headers to every response of `app` (a plain
    ASGI middleware: no per-request task or body buffering)."""
    app.add_middleware(GuardMiddleware, guard=guard)


class GuardMiddleware:
    def __init__(self, app, guard: Guard):
        self.app = app
        self.guard = guard

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        from starlette.datastructures import MutableHeaders
        from starlette.requests import Request

        request = Request(scope)
        query_token = request.query_params.get("token")
        supplied = (
            bearer(request.headers.get("authorization"))
            or query_token
            or request.cookies.get(TOKEN_COOKIE)
        )
        if not self.guard.token_ok(supplied):
            return await _denied()(scope, receive, send)
        if query_token is not None and request.method == "GET":
            return await _strip_token(request, self.guard)(scope, receive, send)
        sid = request.cookies.get(SESSION_COOKIE)
        cookies = []
        if not sid:
            sid = secrets.token_urlsafe(24)
            cookies.append(_cookie(SESSION_COOKIE, sid))
        if query_token is not None and self.guard.token is not None:
            cookies.append(_cookie(TOKEN_COOKIE, self.guard.token))
        state = scope.setdefault("state", {})
        state["sid"], state["csrf"] = sid, self.guard.csrf_for(sid)

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for k, v in HEADERS.items():
                    if k not in headers:
                        headers[k] = v
                for c in cookies:
                    headers.append("set-cookie", c)
            await send(message)

        await self.app(scope, receive, send_with_headers)


def _cookie(name: str, value: str) -> str:
    return f"{name}={value}; HttpOnly; Path=/; SameSite=strict"


def _denied():
    from starlette.responses import PlainTextResponse

    return _headers(
        PlainTextResponse(
            "401: this console needs its access token; open the URL "
            "that `evo0-eval serve --lan` printed",
            status_code=401,
        )
    )


def _strip_token(request, guard: Guard):
    """`?token=` once: answer with the cookie and the same URL without the token."""
    from starlette.responses import RedirectResponse

    rest = [(k, v) for k, v in request.query_params.multi_items() if k != "token"]
    resp = RedirectResponse(
        request.url.path + ("?" + urlencode(rest) if rest else ""), status_code=303
    )
    # only a tokened console has a ?token= to strip
    resp.headers.append("set-cookie", _cookie(TOKEN_COOKIE, guard.token))  # type: ignore[arg-type]
    return _headers(resp)


def _headers(resp):
    for k, v in HEADERS.items():
        resp.headers.setdefault(k, v)
    return resp
