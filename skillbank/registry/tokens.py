"""API tokens: random secrets, stored only as their sha256, with scopes read/write/admin."""

from __future__ import annotations

import hashlib
import secrets
from collections.abc import Iterable
from datetime import datetime

import sqlalchemy as sa

from skillbank.errors import AuthError, ConfigError, NotFoundError
from skillbank.registry.db import Database
from skillbank.registry.domain import SCOPES, TokenInfo
from skillbank.registry.models import TokenRow, utcnow

TOKEN_PREFIX = "sbk_"


def hash_token(secret: str) -> str:
    """sha256 hex digest of a token secret (what the database keeps)."""
    return hashlib.sha256(secret.encode("utf-8")).hexdigest()


def _info(row: TokenRow | sa.Row[int, str, str, datetime]) -> TokenInfo:
    return TokenInfo(row.id, row.name, frozenset(row.scopes.split()), row.created_at)


# Built once: a request with a token runs it before anything else.
_BY_HASH = sa.select(TokenRow.id, TokenRow.name, TokenRow.scopes, TokenRow.created_at).where(
    TokenRow.token_hash == sa.bindparam("token_hash"), ~TokenRow.revoked
)


def create_token(db: Database, scopes: Iterable[str], name: str = "") -> tuple[str, TokenInfo]:
    """A new token with ``scopes``; returns the secret (shown once) and its record."""
    wanted = sorted(set(scopes))
    unknown = [s for s in wanted if s not in SCOPES]
    if not wanted or unknown:
        raise ConfigError(f"scopes must be among {list(SCOPES)}, got {wanted}", scopes=wanted)
    secret = TOKEN_PREFIX + secrets.token_urlsafe(32)
    with db.session(write=True) as s:
        row = TokenRow(
            name=name, token_hash=hash_token(secret), scopes=" ".join(wanted), created_at=utcnow()
        )
        s.add(row)
        s.flush()
        return secret, _info(row)


def authenticate(db: Database, secret: str) -> TokenInfo:
    """The token a secret belongs to; :class:`AuthError` if unknown or revoked.

    One indexed statement on a plain connection, no ORM session: cheap enough for the API to
    run in its event loop on every request that presents a token.
    """
    token_hash = hash_token(secret)
    row = db.read(lambda conn: conn.execute(_BY_HASH, {"token_hash": token_hash}).one_or_none())
    if row is None:
        raise AuthError("invalid or revoked token")
    return _info(row)


def revoke_token(db: Database, token_id: int) -> None:
    """Revoke a token by id."""
    with db.session(write=True) as s:
        row = s.get(TokenRow, token_id)
        if row is None:
            raise NotFoundError(f"no token with id {token_id}")
        row.revoked = True


def list_tokens(db: Database) -> tuple[TokenInfo, ...]:
    """Every token that is not revoked."""
    with db.session() as s:
        rows = s.execute(
            sa.select(TokenRow).where(~TokenRow.revoked).order_by(TokenRow.id)
        ).scalars()
        return tuple(_info(r) for r in rows)
