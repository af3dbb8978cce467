"""skillbank: a skill library and composition registry for robot learning with temporal logic."""

__version__ = "0.1.0"
