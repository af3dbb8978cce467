"""A world definition: one frozen, canonical object behind a TOML file, an entry point and a
Python call alike (as Gymnasium's ``EnvSpec`` is behind ``register``).

A definition says which Gymnasium environment to make and how, how its observation becomes
the state vector (:mod:`skillbank.layout`), and what skillbank needs to speak TLTL about it:
fields, constants, predicates (expressions, or a label function's outputs), the episode's
length and what the env's own ``terminated`` means, and the optional capabilities (an exact
model, a reset to chosen states for the reverse curriculum, relabelable goal fields).

:meth:`WorldDefinition.from_mapping` checks every key and names the bad one
(:class:`~skillbank.errors.WorldDefinitionError`); nothing is imported here.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from skillbank.errors import SkillbankError, WorldDefinitionError, close_matches
from skillbank.spec import StateSignature
from skillbank.worlds.lines import line_in_file

Termination = Literal["ignore", "end"]
#: ``namespace/Name-vN`` (Gymnasium's id grammar with the namespace required).
WORLD_ID = re.compile(r"^[A-Za-z][\w.-]*/[A-Za-z][\w.:-]*-v\d+$")
_IMPORTABLE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")
_MODULE = re.compile(r"^[A-Za-z_][\w.]*$")
TOP_KEYS = (
    "id",
    "aliases",
    "env",
    "entry_point",
    "imports",
    "kwargs",
    "description",
    "episode_steps",
    "episode_steps_kwarg",
    "termination",
    "observation",
    "fields",
    "constants",
    "predicates",
    "labels",
    "model",
    "training",
)
SECTION_KEYS: Mapping[str, tuple[str, ...]] = {
    "observation": ("keys", "grid", "size"),
    "labels": ("function", "predicates", "non_actionable"),
    "model": ("source",),
    "training": ("curriculum_radii", "goal_fields", "achieved_field", "path_field", "reset"),
}


@dataclass(frozen=True)
class TrainingAids:
    """Optional training aids a world declares.

    :param curriculum_radii: the reverse curriculum's start and final radius (world units).
    :param goal_fields: fields hindsight relabelling may rewrite with ``achieved_field``'s
        values (goals that no action or dynamics depend on).
    :param path_field: the field pictures draw as a path (an end effector's position).
    :param reset: how the reverse curriculum places a start: ``"options"`` (the env's own
        ``reset`` takes ``start_near`` and ``start_radius``), ``"module:function"`` (a
        function of an installed package, called as ``function(env, goal_test, radius,
        rng)`` after a reset, returning the new observation), or empty (no curriculum).
    """

    curriculum_radii: tuple[float, float] | None = None
    goal_fields: tuple[str, ...] = ()
    achieved_field: str = ""
    path_field: str = ""
    reset: str = ""


@dataclass(frozen=True, eq=False)
class WorldDefinition:
    """Everything needed to make a world and speak TLTL about it (see the module docstring).

    Build one with :meth:`from_mapping` (the TOML structure) or directly; :meth:`to_json`
    is its canonical form and :attr:`fingerprint` the hash of what decides behaviour.
    """

    id: str
    episode_steps: int
    env: str = ""
    entry_point: str = ""
    imports: tuple[str, ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""
    aliases: tuple[str, ...] = ()
    episode_steps_kwarg: str = ""
    termination: Termination = "ignore"
    observation_keys: tuple[str, ...] = ()
    observation_grid: tuple[int, ...] = ()
    observation_size: int | None = None
    fields: tuple[tuple[str, int | tuple[int, int]], ...] = ()
    constants: tuple[tuple[str, float | tuple[float, ...]], ...] = ()
    predicates: tuple[tuple[str, str, bool], ...] = ()
    labels_function: str = ""
    label_predicates: tuple[tuple[str, bool], ...] = ()
    model_source: str = ""
    training: TrainingAids = TrainingAids()
    #: where it was read from (not part of the definition)
    origin: str = "python"

    def __post_init__(self) -> None:
        _check_definition(self)

    # ---- derived facts ------------------------------------------------------------------------

    @property
    def label_names(self) -> tuple[str, ...]:
        """The predicates a label function decides, in its output order."""
        return tuple(name for name, _ in self.label_predicates)

    def constant_values(self) -> tuple[float, ...]:
        """The constants' values flattened in their declared order."""
        out: list[float] = []
        for _, value in self.constants:
            out.extend(value if isinstance(value, tuple) else (value,))
        return tuple(out)

    def signature_for(self, size: int) -> StateSignature:
        """The state signature when the observation gives ``size`` values: the declared
        fields, then one field per labelled predicate (``rho_NAME``), then the constants."""
        fields: dict[str, int | tuple[int, int]] = {}
        for name, slot in self.fields:
            stop = slot + 1 if isinstance(slot, int) else slot[1]
            if stop > size:
                raise self.error(
                    f"field {name!r} reaches index {stop - 1}, beyond the observation's "
                    f"{size} values",
                    key=f"fields.{name}",
                )
            fields[name] = slot
        at = size
        predicates: dict[str, str | tuple[str, bool]] = {
            name: (expr, actionable) for name, expr, actionable in self.predicates
        }
        for name, actionable in self.label_predicates:
            fields[f"rho_{name}"] = at
            predicates[name] = (f"rho_{name} > 0", actionable)
            at += 1
        for name, value in self.constants:
            if isinstance(value, tuple):
                fields[name] = (at, at + len(value))
                at += len(value)
            else:
                fields[name] = at
                at += 1
        try:
            return StateSignature.build(dim=at, fields=fields, predicates=predicates)
        except SkillbankError as exc:
            raise self.error(str(exc), key=_key_of(str(exc))) from None

    def error(self, message: str, key: str = "") -> WorldDefinitionError:
        """A :class:`WorldDefinitionError` about this definition (its origin, ``key`` and,
        for a world file, the key's line)."""
        return WorldDefinitionError(
            message, origin=self.origin, key=key, line=line_in_file(self.origin, key)
        )

    def to_json(self) -> dict[str, Any]:
        """The canonical, JSON-safe form (what the registry stores and ``world show`` prints)."""
        return {
            "id": self.id,
            "aliases": list(self.aliases),
            "env": self.env,
            "entry_point": self.entry_point,
            "imports": list(self.imports),
            "kwargs": _plain(self.kwargs),
            "description": self.description,
            "episode_steps": self.episode_steps,
            "episode_steps_kwarg": self.episode_steps_kwarg,
            "termination": self.termination,
            "observation": {
                "keys": list(self.observation_keys),
                "grid": list(self.observation_grid),
                "size": self.observation_size,
            },
            "fields": {n: (s if isinstance(s, int) else list(s)) for n, s in self.fields},
            "constants": {n: (list(v) if isinstance(v, tuple) else v) for n, v in self.constants},
            "predicates": {n: {"expr": e, "actionable": a} for n, e, a in self.predicates},
            "labels": {
                "function": self.labels_function,
                "predicates": [n for n, _ in self.label_predicates],
                "non_actionable": [n for n, a in self.label_predicates if not a],
            },
            "model": {"source": self.model_source},
            "training": {
                "curriculum_radii": None
                if self.training.curriculum_radii is None
                else list(self.training.curriculum_radii),
                "goal_fields": list(self.training.goal_fields),
                "achieved_field": self.training.achieved_field,
                "path_field": self.training.path_field,
                "reset": self.training.reset,
            },
        }

    def identity(self, signature: StateSignature) -> dict[str, Any]:
        """What the fingerprint hashes: env, kwargs, observation layout, fields, constants,
        predicates in canonical text, labels and episode handling (not the description,
        aliases, imports or training aids, which change no behaviour)."""
        return {
            "env": self.env,
            "entry_point": self.entry_point,
            "kwargs": _plain(self.kwargs),
            "observation": {
                "keys": list(self.observation_keys),
                "grid": list(self.observation_grid),
                "dim": signature.dim,
            },
            "signature": signature.to_dict(),
            "constants": {n: (list(v) if isinstance(v, tuple) else v) for n, v in self.constants},
            "labels": {"function": self.labels_function, "predicates": list(self.label_names)},
            "episode_steps": self.episode_steps,
            "episode_steps_kwarg": self.episode_steps_kwarg,
            "termination": self.termination,
        }

    def fingerprint_for(self, signature: StateSignature) -> str:
        """``sha256`` of :meth:`identity`'s canonical JSON."""
        text = json.dumps(self.identity(signature), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    # ---- construction -------------------------------------------------------------------------

    @classmethod
    def from_mapping(cls, doc: Mapping[str, Any], origin: str = "python") -> WorldDefinition:
        """Build a definition from the TOML structure; every bad key is named."""
        return _from_mapping(doc, origin)


def _key_of(message: str) -> str:
    match = re.search(r"(field|predicate) '([^']+)'", message)
    if not match:
        return ""
    return f"{'fields' if match.group(1) == 'field' else 'predicates'}.{match.group(2)}"


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in sorted(value.items())}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


# ---- checks -----------------------------------------------------------------------------------


def _check_definition(d: WorldDefinition) -> None:
    err = d.error
    if not isinstance(d.id, str) or not WORLD_ID.match(d.id):
        raise err(f"id {d.id!r} is not namespace/Name-vN (e.g. 'lab/Reach-v0')", key="id")
    if bool(d.env) == bool(d.entry_point):
        raise err("give exactly one of env (a Gymnasium id) and entry_point", key="env")
    if d.entry_point and not _IMPORTABLE.match(d.entry_point):
        raise err(f"entry_point {d.entry_point!r} is not 'module:attribute'", key="entry_point")
    for module in d.imports:
        if not _MODULE.match(module):
            raise err(f"imports: {module!r} is not a module name", key="imports")
    _check_episode(d)
    if d.observation_keys and d.observation_grid:
        raise err("observation: give keys (a Dict space) or grid (a Discrete one), not both")
    if any(n < 1 for n in d.observation_grid):
        raise err("observation.grid: every axis needs at least one cell", key="observation.grid")
    if d.labels_function and not _IMPORTABLE.match(d.labels_function):
        raise err("labels.function must be 'module:function'", key="labels.function")
    if bool(d.labels_function) != bool(d.label_predicates):
        raise err("labels: a function needs predicates and predicates a function", key="labels")
    reset = d.training.reset
    if reset and reset != "options" and not _IMPORTABLE.match(reset):
        raise err("training.reset is 'options' or 'module:function'", key="training.reset")
    _check_names(d)


def _check_episode(d: WorldDefinition) -> None:
    if not isinstance(d.episode_steps, int) or isinstance(d.episode_steps, bool):
        raise d.error("episode_steps must be an integer", key="episode_steps")
    if d.episode_steps < 1:
        raise d.error(f"episode_steps must be positive, got {d.episode_steps}", "episode_steps")
    if d.termination not in ("ignore", "end"):
        raise d.error(
            f"termination must be 'ignore' or 'end', got {d.termination!r}", key="termination"
        )


def _check_names(d: WorldDefinition) -> None:
    fields = {n for n, _ in d.fields} | {n for n, _ in d.constants}
    for name in (*d.training.goal_fields, d.training.achieved_field, d.training.path_field):
        if name and name not in fields:
            matches = close_matches(name, fields)
            hint = f" (did you mean {', '.join(map(repr, matches))}?)" if matches else ""
            raise d.error(f"training names the unknown field {name!r}{hint}", key="training")
    clash = {n for n, _ in d.label_predicates} & {n for n, _, _ in d.predicates}
    if clash:
        raise d.error(f"{sorted(clash)} are defined both by expressions and by labels", "labels")


# ---- reading the TOML structure ---------------------------------------------------------------


def _from_mapping(doc: Mapping[str, Any], origin: str) -> WorldDefinition:
    def err(message: str, key: str) -> WorldDefinitionError:
        return WorldDefinitionError(message, origin=origin, key=key)

    _unknown_keys(doc, TOP_KEYS, "", err)
    for section, allowed in SECTION_KEYS.items():
        _unknown_keys(_table(doc, section, err), allowed, f"{section}.", err)
    for required in ("id", "episode_steps"):
        if required not in doc:
            raise err(f"the key {required!r} is required", required)
    obs = _table(doc, "observation", err)
    labels = _table(doc, "labels", err)
    training = _table(doc, "training", err)
    non_actionable = set(_strings(labels, "non_actionable", err, "labels."))
    label_names = _strings(labels, "predicates", err, "labels.")
    if non_actionable - set(label_names):
        raise err("labels.non_actionable names predicates the labels lack", "labels")
    radii = training.get("curriculum_radii")
    return WorldDefinition(
        id=_string(doc, "id", err),
        episode_steps=doc["episode_steps"],
        env=_string(doc, "env", err),
        entry_point=_string(doc, "entry_point", err),
        imports=_strings(doc, "imports", err),
        kwargs=dict(_table(doc, "kwargs", err)),
        description=_string(doc, "description", err),
        aliases=_strings(doc, "aliases", err),
        episode_steps_kwarg=_string(doc, "episode_steps_kwarg", err),
        termination=doc.get("termination", "ignore"),
        observation_keys=_strings(obs, "keys", err, "observation."),
        observation_grid=tuple(_ints(obs, "grid", err)),
        observation_size=_optional_int(obs, "size", err),
        fields=_fields(_table(doc, "fields", err), err),
        constants=_constants(_table(doc, "constants", err), err),
        predicates=_predicates(_table(doc, "predicates", err), err),
        labels_function=_string(labels, "function", err, "labels."),
        label_predicates=tuple((n, n not in non_actionable) for n in label_names),
        model_source=_string(_table(doc, "model", err), "source", err, "model."),
        training=TrainingAids(
            curriculum_radii=None if radii is None else _radii(radii, err),
            goal_fields=_strings(training, "goal_fields", err, "training."),
            achieved_field=_string(training, "achieved_field", err, "training."),
            path_field=_string(training, "path_field", err, "training."),
            reset=_string(training, "reset", err, "training."),
        ),
        origin=origin,
    )


Err = Any  # (message, key) -> WorldDefinitionError


def _unknown_keys(doc: Mapping[str, Any], allowed: Sequence[str], prefix: str, err: Err) -> None:
    for key in doc:
        if key not in allowed:
            matches = close_matches(str(key), allowed)
            hint = f"; did you mean {', '.join(map(repr, matches))}?" if matches else ""
            raise err(f"unknown key {prefix}{key!r}{hint}", f"{prefix}{key}")


def _table(doc: Mapping[str, Any], key: str, err: Err) -> Mapping[str, Any]:
    value = doc.get(key, {})
    if not isinstance(value, Mapping):
        raise err(f"{key} must be a table, got {type(value).__name__}", key)
    return value


def _string(doc: Mapping[str, Any], key: str, err: Err, prefix: str = "") -> str:
    value = doc.get(key, "")
    if not isinstance(value, str):
        raise err(f"{prefix}{key} must be a string, got {value!r}", prefix + key)
    return value


def _strings(doc: Mapping[str, Any], key: str, err: Err, prefix: str = "") -> tuple[str, ...]:
    value = doc.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise err(f"{prefix}{key} must be a list of strings, got {value!r}", prefix + key)
    return tuple(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _ints(doc: Mapping[str, Any], key: str, err: Err) -> list[int]:
    value = doc.get(key, [])
    if not isinstance(value, list) or not all(_is_int(v) for v in value):
        raise err(f"observation.{key} must be a list of integers, got {value!r}", key)
    return list(value)


def _optional_int(doc: Mapping[str, Any], key: str, err: Err) -> int | None:
    value = doc.get(key)
    if value is not None and (not _is_int(value) or value < 1):
        raise err(f"observation.{key} must be a positive integer, got {value!r}", key)
    return value


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _fields(doc: Mapping[str, Any], err: Err) -> tuple[tuple[str, int | tuple[int, int]], ...]:
    out: list[tuple[str, int | tuple[int, int]]] = []
    for name, slot in doc.items():
        if _is_int(slot) and slot >= 0:
            out.append((name, int(slot)))
        elif (
            isinstance(slot, list)
            and len(slot) == 2
            and all(_is_int(v) for v in slot)
            and 0 <= slot[0] < slot[1]
        ):
            out.append((name, (int(slot[0]), int(slot[1]))))
        else:
            raise err(
                f"field {name!r}: expected an index or [start, stop) with start < stop, "
                f"got {slot!r}",
                f"fields.{name}",
            )
    return tuple(out)


def _constants(doc: Mapping[str, Any], err: Err) -> tuple[tuple[str, Any], ...]:
    out: list[tuple[str, Any]] = []
    for name, value in doc.items():
        if _number(value):
            out.append((name, float(value)))
        elif isinstance(value, list) and value and all(_number(v) for v in value):
            out.append((name, tuple(float(v) for v in value)))
        else:
            raise err(
                f"constant {name!r}: expected a number or a list of numbers, got {value!r}",
                f"constants.{name}",
            )
    return tuple(out)


def _predicates(doc: Mapping[str, Any], err: Err) -> tuple[tuple[str, str, bool], ...]:
    out: list[tuple[str, str, bool]] = []
    for name, value in doc.items():
        if isinstance(value, str):
            out.append((name, value, True))
            continue
        if isinstance(value, Mapping):
            extra = set(value) - {"expr", "actionable"}
            expr, actionable = value.get("expr"), value.get("actionable", True)
            if not extra and isinstance(expr, str) and isinstance(actionable, bool):
                out.append((name, expr, actionable))
                continue
        raise err(
            f'predicate {name!r}: expected "expression" or {{ expr = "...", actionable = '
            f"false }}, got {value!r}",
            f"predicates.{name}",
        )
    return tuple(out)


def _radii(value: Any, err: Err) -> tuple[float, float]:
    if isinstance(value, list) and len(value) == 2 and all(_number(v) for v in value):
        return float(value[0]), float(value[1])
    raise err("training.curriculum_radii is [start, final]", "training.curriculum_radii")
