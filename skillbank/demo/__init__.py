"""``make demo``: the thesis' case studies, reproduced through the REST API.

``python -m skillbank.demo --world grid`` trains the grid-world skills ``phi1 = F r & F g`` and
``phi2 = F b``, registers them with a registry served on loopback (SQLite), composes
``phi1 & phi2`` and ``phi1 | phi2`` through ``POST /api/v1/compositions``, validates every
skill and composition through ``POST /api/v1/validations``, prints a table and saves the
policies' pictures (one panel per automaton state, like the thesis' Figure 6.2).
``--world plates`` runs the robot version (``traverse``, ``interrupt`` and their conjunction on
``PlatesEE-v0``), which takes minutes.
"""
