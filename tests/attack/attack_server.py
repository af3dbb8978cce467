"""What the attack suite knows of its server: the limits it runs with, and the target."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import httpx
from serving import HEALTH, Server

from skillbank.registry import Database

MiB = 1024 * 1024
MAX_UPLOAD = 8 * MiB


@dataclass
class Target:
    """The server under attack, its write token and its database (to count rows)."""

    server: Server
    token: str
    db: Database
    temp_dir: Path
    backend: str

    @property
    def url(self) -> str:
        return self.server.url

    @property
    def write(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}

    def healthy(self) -> bool:
        answer = httpx.get(f"{self.url}{HEALTH}", timeout=10)
        return answer.status_code == 200 and answer.json()["status"] == "ok"
