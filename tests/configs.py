"""Small mission configs for the tests: a base dict with per-test overrides merged in."""

from __future__ import annotations

from bapp.model.config import MissionConfig


def mission_config(base: dict, **overrides) -> MissionConfig:
    """``MissionConfig.from_dict`` of ``base`` with ``overrides`` on top; a dict override
    updates that section (``grid={"rows": 9}`` keeps the base's columns)."""
    d = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    for k, v in overrides.items():
        if isinstance(v, dict):
            d.setdefault(k, {}).update(v)
        else:
            d[k] = v
    return MissionConfig.from_dict(d)
