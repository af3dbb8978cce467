"""Fixtures of the skills tests."""

from __future__ import annotations

import pytest
from skills_cases import PHI_1, PHI_2


@pytest.fixture(params=[PHI_1, PHI_2])
def seed_spec(request: pytest.FixtureRequest) -> str:
    """Each of the thesis' two grid-world skills."""
    return str(request.param)
