"""skillbank.api: the REST API (FastAPI), built by :func:`create_app`."""

from skillbank.api.app import API_PREFIX, create_app, prepare_database

__all__ = ["API_PREFIX", "create_app", "prepare_database"]
