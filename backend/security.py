"""Security headers on every response (API, dashboard, errors, the 413 of the upload limit).

The dashboard runs no inline script: ``script-src 'self'``.  Plotly injects its own ``<style>``
elements, hence ``style-src 'unsafe-inline'`` (styles cannot run code).  A route may send its own
policy (the study report: a nonce for its inline scripts and a sandbox, see ``report_policy``);
the default is only added where none is set.
"""

from __future__ import annotations

from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

DASHBOARD_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob:; font-src 'self' data:; connect-src 'self'; "
    "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)
HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
}


def security_headers() -> dict[str, str]:
    """The headers every response gets (the dashboard's policy unless a route sets its own)."""
    return {**HEADERS, "Content-Security-Policy": DASHBOARD_POLICY}


def report_policy(nonce: str) -> str:
    """The study report: only its own two scripts run, in a sandbox without the dashboard's
    origin (no cookie, no localStorage, no API call with the user's key)."""
    return (
        "sandbox allow-scripts allow-downloads; default-src 'none'; "
        f"script-src 'nonce-{nonce}'; style-src 'unsafe-inline'; img-src data: blob:; "
        "font-src data:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
    )


class SecurityHeaders:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for name, value in HEADERS.items():
                    headers.setdefault(name, value)
                headers.setdefault("Content-Security-Policy", DASHBOARD_POLICY)
            await send(message)

        await self.app(scope, receive, with_headers)
