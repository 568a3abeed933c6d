"""API tokens: random secrets shown once and stored as their SHA-256, each with a name, the
tenant whose reports it reaches, and its scopes (read, submit, admin). While no token is
made the service is open (every caller is the one tenant ""): the embedded default, for
loopback only; once a token has been made the service stays closed, even with every token
revoked."""

from __future__ import annotations

import hashlib
import hmac
import secrets
import time
from dataclasses import dataclass
from typing import Any

from service.errors import ParameterError
from service.runtime.storage import Store

SCOPES = ("read", "submit", "admin")
PREFIX = "mct_"  # tokens are recognisable in a leaked log or a secret scanner


@dataclass(frozen=True)
class Token:
    id: str
    name: str
    tenant: str
    scopes: tuple[str, ...]
    created: float
    revoked: float | None = None


def _hash(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def create_token(store: Store, name: str, tenant: str, scopes: tuple[str, ...]) -> tuple[Token, str]:
    """A new token and its secret (the only time the secret is seen)."""
    bad = [s for s in scopes if s not in SCOPES]
    if bad or not scopes:
        raise ParameterError("scopes", f"give one or more of {', '.join(SCOPES)} (got {', '.join(scopes) or 'none'})")
    if not name.strip() or not tenant.strip():
        raise ParameterError("name" if not name.strip() else "tenant", "must not be empty")
    secret = PREFIX + secrets.token_urlsafe(32)
    token = Token(secrets.token_hex(4), name.strip()[:100], tenant.strip()[:100], tuple(scopes), time.time())
    with store.connect() as db:
        db.execute(
            "INSERT INTO tokens (id, name, tenant, scopes, hash, created) VALUES (?, ?, ?, ?, ?, ?)",
            (token.id, token.name, token.tenant, ",".join(token.scopes), _hash(secret), token.created),
        )
    return token, secret


def list_tokens(store: Store) -> list[Token]:
    with store.connect() as db:
        rows = db.execute("SELECT id, name, tenant, scopes, created, revoked FROM tokens ORDER BY created").fetchall()
    return [_token(r) for r in rows]


def revoke_token(store: Store, token_id: str) -> bool:
    with store.connect() as db:
        cur = db.execute("UPDATE tokens SET revoked = ? WHERE id = ? AND revoked IS NULL", (time.time(), token_id))
        return bool(cur.rowcount == 1)


def closed(store: Store) -> bool:
    """Whether calls need a token: once one was made. Revoking every token does not open the
    service again (it locks it)."""
    with store.connect() as db:
        return db.execute("SELECT 1 FROM tokens LIMIT 1").fetchone() is not None


def token_of(store: Store, secret: str) -> Token | None:
    """The active token with this secret, or None."""
    if not secret.startswith(PREFIX) or len(secret) > 200:
        return None
    with store.connect() as db:
        r = db.execute(
            "SELECT id, name, tenant, scopes, created, revoked FROM tokens WHERE hash = ? AND revoked IS NULL",
            (_hash(secret),),
        ).fetchone()
    return _token(r) if r else None


def _token(r: Any) -> Token:
    """A Token of a row's first six columns (id, name, tenant, scopes, created, revoked)."""
    return Token(r[0], r[1], r[2], tuple(r[3].split(",")), r[4], r[5])


# --- the web page's sessions ------------------------------------------------------------------

SESSION_S = 12 * 3600.0  # a sign-in lasts this long (then the page asks for the token again)


@dataclass(frozen=True)
class Session:
    """A signed-in page: the token it was made from, its CSRF token, when it ends."""

    token: Token
    csrf: str
    expires: float


def create_session(store: Store, token: Token, lasts: float = SESSION_S) -> tuple[str, Session]:
    """A new session of the token (at sign-in): its secret for the cookie (stored hashed, never
    the API token) and the session with a CSRF token of its own. Ended sessions are cleared."""
    secret, csrf, now = secrets.token_urlsafe(32), secrets.token_urlsafe(24), time.time()
    with store.connect() as db:
        db.execute("DELETE FROM sessions WHERE expires < ?", (now,))
        db.execute(
            "INSERT INTO sessions (id, token, csrf, created, expires) VALUES (?, ?, ?, ?, ?)",
            (_hash(secret), token.id, csrf, now, now + lasts),
        )
    return secret, Session(token, csrf, now + lasts)


def session_of(store: Store, secret: str) -> Session | None:
    """The session of a cookie's secret while it lasts and its token is not revoked, or None."""
    if not secret or len(secret) > 200:
        return None
    with store.connect() as db:
        r = db.execute(
            "SELECT t.id, t.name, t.tenant, t.scopes, t.created, t.revoked, s.csrf, s.expires FROM sessions s "
            "JOIN tokens t ON t.id = s.token WHERE s.id = ? AND s.expires > ? AND t.revoked IS NULL",
            (_hash(secret), time.time()),
        ).fetchone()
    return Session(_token(r), r[6], r[7]) if r else None


def end_session(store: Store, secret: str) -> None:
    """Sign-out: the session is gone (its cookie, kept by a copy, opens nothing any more)."""
    with store.connect() as db:
        db.execute("DELETE FROM sessions WHERE id = ?", (_hash(secret),))


# --- CSRF tokens of pages without a session ---------------------------------------------------


_KEYS: dict[str, bytes] = {}  # the store's CSRF key, read once per process


def _csrf_key(store: Store) -> bytes:
    """The store's key for the CSRF tokens of pages without a session (made once, in the store:
    every API process of it signs and checks with the same)."""
    cached = _KEYS.get(store.url or str(store.root))
    if cached is not None:
        return cached
    with store.connect() as db:
        row = db.execute("SELECT value FROM meta WHERE key = 'csrf_key'").fetchone()
        if row is None:
            db.execute(
                "INSERT INTO meta (key, value) VALUES ('csrf_key', ?) ON CONFLICT (key) DO NOTHING",
                (secrets.token_hex(32),),
            )
            row = db.execute("SELECT value FROM meta WHERE key = 'csrf_key'").fetchone()
    key = _KEYS[store.url or str(store.root)] = bytes.fromhex(row[0])
    return key


def new_csrf(store: Store) -> str:
    """A CSRF token made by the server: a nonce and its HMAC under the store's key."""
    nonce = secrets.token_urlsafe(18)
    return nonce + "." + hmac.new(_csrf_key(store), nonce.encode(), "sha256").hexdigest()[:32]


def csrf_made_here(store: Store, value: str) -> bool:
    """Whether a CSRF token is one this store's server made (a client cannot choose its own)."""
    nonce, _, mac = value.partition(".")
    if not nonce or len(value) > 100:
        return False
    want = hmac.new(_csrf_key(store), nonce.encode(), "sha256").hexdigest()[:32]
    return hmac.compare_digest(want, mac)
