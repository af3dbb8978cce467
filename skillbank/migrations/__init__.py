"""Alembic migrations of the registry schema (shipped inside the package).

Run them with ``skillbank db upgrade`` or :func:`skillbank.registry.migrate.upgrade`; no
``alembic.ini`` is needed, the configuration is built in code.
"""
