"""The planner registry: each planner declares its name, class, config class and look once.

    from bapp.config import PlannerConfig
    from bapp.planners import Planner
    from bapp.registry import register_planner

    @dataclass
    class GreedyConfig(PlannerConfig):
        name: str = "greedy"

    @register_planner(name="greedy", config=GreedyConfig, label="Greedy", color="#8c564b", abbrev="G")
    class GreedyPlanner(Planner):
        def plan(self, req): ...

Everything that lists planners reads this registry: config validation (``planner.name``),
the Hydra schema of the ``planner`` config group (registered by the CLI), the warm-up of the
workers, the colours, labels and abbreviations of the figures and the rivals of the report.

The built-in planners register when :mod:`bapp.planners` is imported. A planner of another
package registers the same way and is found through the entry-point group ``bapp.planners``
(``<name> = <module>:<Class>`` in its ``entry_points.txt``): the registry imports those
modules the first time it is asked for a name it does not know, or for the whole list. Only
classes registered with :func:`register_planner` are ever accepted as planners; an entry
point that names anything else is refused with one line.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from .config import ConfigError, PlannerConfig

if TYPE_CHECKING:
    from .planners import Planner

ENTRY_POINT_GROUP = "bapp.planners"


@dataclass(frozen=True)
class PlannerSpec:
    """One registered planner: what builds it, what configures it, how figures show it."""

    name: str  # the value of planner.name and of the `planner` results column
    planner: type  # a subclass of bapp.planners.Planner, built as planner(config, rng)
    config: type  # its PlannerConfig subclass: the keys it reads, their defaults and checks
    label: str  # legend and table label, e.g. "BAPP-SIG"
    color: str  # matplotlib colour of its lines and cells
    abbrev: str  # one or two letters, for the ranking strings of the sensitivity figure

    @property
    def keys(self) -> list[str]:
        """The config keys this planner reads (``name`` first)."""
        return [f.name for f in dataclasses.fields(self.config)]


_SPECS: dict[str, PlannerSpec] = {}
_entry_points_loaded = False


def register_planner(*, name: str, config: type, label: str, color: str, abbrev: str) -> Callable[[type], type]:
    """Class decorator: register a Planner subclass under ``name`` with its config class."""

    def register(cls: type) -> type:
        from .planners import Planner

        if not (isinstance(cls, type) and issubclass(cls, Planner)):
            raise TypeError(f"register_planner(name={name!r}): {cls!r} is not a subclass of bapp.planners.Planner")
        if not (isinstance(config, type) and issubclass(config, PlannerConfig) and dataclasses.is_dataclass(config)):
            raise TypeError(f"register_planner(name={name!r}): config={config!r} is not a PlannerConfig dataclass")
        if config().name != name:
            raise TypeError(f"register_planner(name={name!r}): {config.__name__}.name defaults to "
                            f"{config().name!r}; it must default to the registered name")
        old = _SPECS.get(name)
        if old is not None and (old.planner.__module__, old.planner.__qualname__) != (cls.__module__, cls.__qualname__):
            raise TypeError(f"register_planner(name={name!r}): already registered by "
                            f"{old.planner.__module__}.{old.planner.__qualname__}")
        cls.name = name
        _SPECS[name] = PlannerSpec(name, cls, config, label, color, abbrev)
        return cls

    return register


def _load_builtins() -> None:
    from . import planners  # noqa: F401  (registers random, std_itp, sig, tid)


def load_entry_points() -> None:
    """Import the planners other packages declare in the entry-point group ``bapp.planners``."""
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    from importlib.metadata import entry_points

    _load_builtins()
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        where = f"entry point {ep.name} = {ep.value} of group {ENTRY_POINT_GROUP}"
        try:
            obj = ep.load()
        except Exception as exc:  # noqa: BLE001 - a broken plug-in is named, not a traceback
            raise ConfigError(f"{where}: cannot be imported ({type(exc).__name__}: {exc})") from None
        spec = _SPECS.get(ep.name)
        if spec is None or spec.planner is not obj:
            raise ConfigError(f"{where}: not a class registered with bapp.registry.register_planner"
                              f"(name={ep.name!r}, ...); allowed: a registered Planner subclass")


def planner_spec(name: str, key: str = "planner.name") -> PlannerSpec:
    """The registered planner ``name``; a ConfigError naming ``key`` and the allowed names otherwise."""
    _load_builtins()
    if isinstance(name, str) and name not in _SPECS:
        load_entry_points()
    if not isinstance(name, str) or name not in _SPECS:
        raise ConfigError(f"{key}={name!r}: must be one of {', '.join(planner_names())}")
    return _SPECS[name]


def planner_specs() -> list[PlannerSpec]:
    """Every registered planner, the built-in ones first, in the order they registered."""
    load_entry_points()
    return list(_SPECS.values())


def planner_names() -> tuple[str, ...]:
    return tuple(s.name for s in planner_specs())


def describe_configs() -> str:
    return ", ".join(f"{s.name}: {s.config.__name__}" for s in planner_specs())


def make_config(name: str, **keys) -> PlannerConfig:
    """The validated config of planner ``name`` with ``keys`` changed from their defaults."""
    from .config import planner_config

    return planner_config({"name": name, **keys}).validate()


def make_planner(cfg: PlannerConfig, rng) -> "Planner":
    """Build the planner ``cfg.name`` from its validated config and its random generator."""
    spec = planner_spec(getattr(cfg, "name", None))
    if not isinstance(cfg, spec.config):
        raise ConfigError(f"planner={cfg!r}: planner {spec.name} is configured by {spec.config.__name__}")
    return spec.planner(cfg.validate(), rng)
