"""API keys, scopes and the audit log.

Authentication is on as soon as ``REACHLAB_API_TOKEN`` is set or one key exists in
``api_keys`` (revoked keys count: revoking the last key must not open the service).  With
neither, the embedded default, every caller is the anonymous admin.

A key comes as ``Authorization: Bearer <secret>`` or, for the dashboard, as the HttpOnly cookie
``POST /session`` sets (page script can never read it back; links such as the study report
carry it).  A cookie-borne write must also carry ``X-Reachlab-Client`` (a header another site's
form or script cannot add without a CORS preflight this API never grants): no CSRF.

Only the SHA-256 of a secret is stored.  Each API process keeps every key's hash (the table is
small) and reads them again at most every ``CACHE_SECONDS``: a secret is resolved by a hash
and a dict lookup on the event loop, so a made-up key costs no query and no thread hop (one
query each was 3.5 ms of server CPU per 401 in a flood).  A revocation, a new key, or the first
key made while the API runs takes effect within that time.  A client address that fails
authentication ``auth_failure_limit`` times in ``auth_failure_window`` s gets 429 with
Retry-After for its keyed requests until the window ends (``FailureLimit``, per process).
"""

from __future__ import annotations

import hashlib
import hmac
import math
import secrets
import time
from dataclasses import dataclass
from typing import Any

import anyio
from anyio.lowlevel import RunVar
from fastapi import Request
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from backend.db import new_session
from backend.models import KEY_SCOPES, ApiKey, AuditEntry
from backend.problems import ApiProblem
from backend.settings import get_settings

COOKIE = "reachlab_key"
CLIENT_HEADER = "x-reachlab-client"
SECRET_PREFIX = "rlk_"
CACHE_SECONDS = 2.0
MISS_RELOAD_S = 0.25  # an unknown secret reads the keys again, at most this often
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")
BOOTSTRAP_NAME = "REACHLAB_API_TOKEN"


@dataclass(frozen=True)
class Caller:
    """Who makes a request: a key (``key_id``), the bootstrap token (``key_id`` None) or, with
    authentication off, the anonymous local user."""

    key_id: int | None
    name: str
    scope: str

    def allows(self, scope: str) -> bool:
        return KEY_SCOPES.index(self.scope) >= KEY_SCOPES.index(scope)


ANONYMOUS = Caller(None, "anonymous (no key configured)", "admin")


def new_secret() -> str:
    return SECRET_PREFIX + secrets.token_urlsafe(32)  # 256 random bits


def secret_hash(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


# Per database URL: keys once present never leave the table, so "on" is cached for good; "off"
# and resolved secrets for CACHE_SECONDS, so that most requests need no extra thread hop or query.
_enabled: set[str] = set()
_off_until: dict[str, float] = {}
_known: dict[tuple[str, str], tuple[float, Caller | None]] = {}


def _keys_exist(session: Session) -> bool:
    return session.scalar(select(ApiKey.id).limit(1)) is not None


def _enabled_cached() -> bool | None:
    settings = get_settings()
    if settings.api_token or settings.database_url in _enabled:
        return True
    if _off_until.get(settings.database_url, 0.0) > time.monotonic():
        return False
    return None


def auth_enabled() -> bool:
    """Whether keys are in use.  Blocking on a cache miss: call off the event loop."""
    known = _enabled_cached()
    if known is not None:
        return known
    url = get_settings().database_url
    with new_session() as session:
        found = _keys_exist(session)
    if found:
        _enabled.add(url)
    else:
        _off_until[url] = time.monotonic() + CACHE_SECONDS
    return found


async def auth_enabled_async() -> bool:
    known = _enabled_cached()
    return known if known is not None else await run_in_threadpool(auth_enabled)


def _load_keys() -> dict[str, Caller | None]:
    """Every key by the SHA-256 of its secret (None: revoked).  Blocking: call off the loop."""
    with new_session() as session:
        rows = session.execute(
            select(ApiKey.secret_sha256, ApiKey.id, ApiKey.name, ApiKey.scope, ApiKey.revoked_at)
        ).all()
    return {
        digest: None if revoked is not None else Caller(key_id, name, scope)
        for digest, key_id, name, scope, revoked in rows
    }


# Per database URL: (valid until, the keys by hash).
_keys: dict[str, tuple[float, dict[str, Caller | None]]] = {}


def _bootstrap(secret: str) -> Caller | None:
    token = get_settings().api_token
    if token and hmac.compare_digest(secret.encode(), token.encode()):
        return Caller(None, BOOTSTRAP_NAME, "admin")
    return None


def _cached_keys() -> dict[str, Caller | None] | None:
    entry = _keys.get(get_settings().database_url)
    return entry[1] if entry is not None and entry[0] > time.monotonic() else None


def _keys_now(*, missed: bool = False) -> dict[str, Caller | None]:
    """The cached keys, read again when stale, or after a miss when they were read more than
    MISS_RELOAD_S ago (a key created a moment ago by another process is known at once; a flood
    of made-up keys costs at most one read per MISS_RELOAD_S)."""
    url = get_settings().database_url
    keys = _cached_keys()
    loaded = _keys.get(url, (0.0, None))[0] - CACHE_SECONDS
    if keys is None or (missed and time.monotonic() - loaded > MISS_RELOAD_S):
        keys = _load_keys()
        _keys[url] = (time.monotonic() + CACHE_SECONDS, keys)
    return keys


def resolve_secret(secret: str) -> Caller | None:
    """The caller a secret names, or None (unknown or revoked).  Blocking: call off the loop."""
    if (caller := _bootstrap(secret)) is not None:
        return caller
    digest = secret_hash(secret)
    keys = _keys_now()
    if digest not in keys:
        keys = _keys_now(missed=True)
    return keys.get(digest)


async def resolve_secret_async(secret: str) -> Caller | None:
    if (caller := _bootstrap(secret)) is not None:
        return caller
    digest = secret_hash(secret)
    keys = _cached_keys()
    if keys is None or digest not in keys:  # one read per CACHE_SECONDS (MISS_RELOAD_S on a miss)
        async with _reload_lock():
            keys = await run_in_threadpool(_keys_now, missed=keys is not None)
    return keys.get(digest)


_reload: RunVar[anyio.Lock] = RunVar("reachlab_key_reload")


def _reload_lock() -> anyio.Lock:
    try:
        return _reload.get()
    except LookupError:
        lock = anyio.Lock()
        _reload.set(lock)
        return lock


class FailureLimit:
    """Failed authentications per client address in fixed windows of ``window`` s: at most
    ``limit`` each; ``blocked`` says how long an address that used them up must wait."""

    MAX_ADDRESSES = 10_000  # a flood from many addresses must not grow the table without bound

    def __init__(self, limit: int, window: float) -> None:
        self.limit, self.window = limit, window
        self._counts: dict[str, tuple[float, int]] = {}

    def _current(self, address: str, now: float) -> tuple[float, int]:
        start, count = self._counts.get(address, (now, 0))
        return (now, 0) if now - start >= self.window else (start, count)

    def blocked(self, address: str) -> float:
        """Seconds until ``address`` may try again (0: it may now)."""
        now = time.monotonic()
        start, count = self._current(address, now)
        return max(0.0, start + self.window - now) if count >= self.limit else 0.0

    def failed(self, address: str) -> None:
        now = time.monotonic()
        if len(self._counts) >= self.MAX_ADDRESSES:
            self._counts = {a: v for a, v in self._counts.items() if now - v[0] < self.window}
            if len(self._counts) >= self.MAX_ADDRESSES:
                self._counts.clear()
        start, count = self._current(address, now)
        self._counts[address] = (start, count + 1)


def failure_limit(request: Request) -> FailureLimit:
    """The app's limiter (one per app: each test's app starts with a clean slate)."""
    state = request.app.state
    if not hasattr(state, "auth_failures"):
        settings = get_settings()
        state.auth_failures = FailureLimit(
            settings.auth_failure_limit, settings.auth_failure_window
        )
    return state.auth_failures


async def resolve_limited(request: Request, secret: str) -> Caller | None:
    """``resolve_secret_async`` under the client address's failure limit: a 429 once it is used
    up, and an unknown key counts against it (while keys are in use)."""
    limit = failure_limit(request)
    address = request.client.host if request.client else "unknown"
    if (wait := limit.blocked(address)) > 0:
        raise too_many_failures(wait)
    caller = await resolve_secret_async(secret)
    if caller is None and await auth_enabled_async():
        limit.failed(address)
    return caller


def too_many_failures(wait: float) -> ApiProblem:
    return ApiProblem(
        429,
        f"too many requests with an unknown or revoked API key from this address; try again "
        f"in {math.ceil(wait)} s",
        type_="urn:reachlab:problem:too-many-failures",
        title="Too Many Requests",
        headers={"Retry-After": str(math.ceil(wait))},
    )


def unauthorized(detail: str) -> ApiProblem:
    return ApiProblem(
        401,
        detail,
        type_="urn:reachlab:problem:unauthorized",
        title="Unauthorized",
        headers={"WWW-Authenticate": "Bearer"},
    )


def _credential(request: Request) -> tuple[str | None, bool]:
    """(secret, came from the cookie)."""
    scheme, _, value = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip(), False
    cookie = request.cookies.get(COOKIE)
    return (cookie, True) if cookie else (None, False)


async def current_caller(request: Request) -> Caller:
    """The route dependency: who calls (401 when keys are in use and none valid is given)."""
    secret, from_cookie = _credential(request)
    if secret is None:
        if not await auth_enabled_async():
            return ANONYMOUS
        raise unauthorized(
            "this route needs an API key: 'Authorization: Bearer <key>' "
            "(keys: reachlab-admin keys create; or the REACHLAB_API_TOKEN)"
        )
    caller = await resolve_limited(request, secret)
    if caller is None:
        if not await auth_enabled_async():
            # No keys on this server: a stale key (header or cookie) is not an error.
            return ANONYMOUS
        raise unauthorized("unknown or revoked API key")
    if from_cookie and request.method not in SAFE_METHODS and CLIENT_HEADER not in request.headers:
        raise ApiProblem(
            403,
            f"a write authenticated by the session cookie needs the {CLIENT_HEADER} header",
            type_="urn:reachlab:problem:forbidden",
            title="Forbidden",
        )
    return caller


def check_scope(caller: Caller, scope: str) -> Caller:
    if not caller.allows(scope):
        raise ApiProblem(
            403,
            f"this route needs a key with scope {scope!r}; "
            f"key {caller.name!r} has {caller.scope!r}",
            type_="urn:reachlab:problem:forbidden",
            title="Forbidden",
        )
    return caller


def audit(
    session: Session,
    caller: Caller,
    action: str,
    target: str,
    target_id: int,
    detail: dict[str, Any] | None = None,
) -> None:
    """Adds the audit row to ``session``: it commits (or not) with the change it records."""
    session.add(
        AuditEntry(
            key_id=caller.key_id,
            key_name=caller.name[:100],
            action=action,
            target=target,
            target_id=target_id,
            detail=detail,
        )
    )


def check_deployment() -> None:
    """Start-up check: ``REACHLAB_REQUIRE_AUTH`` (set by the Dockerfile and docker-compose) makes
    the API refuse to start with no token and no key, instead of serving everyone."""
    if get_settings().require_auth and not auth_enabled():
        raise RuntimeError(
            "REACHLAB_REQUIRE_AUTH is set but no API key is configured: set REACHLAB_API_TOKEN "
            "or create a key (reachlab-admin keys create --scope admin --name NAME)"
        )
