"""API tokens: random secrets shown once and stored as their SHA-256, each with a name, the
tenant whose reports it reaches, and its scopes (read, submit, admin). While no token is
made the service is open (every caller is the one tenant ""): the embedded default, for
loopback only; once a token has been made the service stays closed, even with every token
revoked."""

from __future__ import annotations

import hashlib
import secrets
import time
from dataclasses import dataclass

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
    return [Token(r[0], r[1], r[2], tuple(r[3].split(",")), r[4], r[5]) for r in rows]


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
    return Token(r[0], r[1], r[2], tuple(r[3].split(",")), r[4], r[5]) if r else None
