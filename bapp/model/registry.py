"""The planner registry: each planner declares its name, class, config class and look once.

    from bapp.model.config import PlannerConfig
    from bapp.model.planners import Planner
    from bapp.model.registry import register_planner

    @dataclass
    class GreedyConfig(PlannerConfig):
        name: str = "greedy"

    @register_planner(name="greedy", config=GreedyConfig, label="Greedy", color="#8c564b", abbrev="G")
    class GreedyPlanner(Planner):
        def plan(self, req): ...

Everything that lists planners reads this registry: config validation (``planner.name``),
the ``planner`` group of ``bapp-run`` (:mod:`bapp.run.planner_source`), the warm-up of the
workers, the colours, labels and abbreviations of the figures and the rivals of the report.

Planners are found through entry points, and loaded lazily: bapp's own four are the entry
points of :data:`BUILTINS`, a planner of another package an entry point of the group
``bapp.planners`` (``<name> = <module>:<Class>``). Asking for one planner imports that
entry point only; listing every planner imports them all. A plug-in that cannot be loaded
(an ImportError, a config default of the wrong type, a target that never registered) is
recorded with a one-line reason (:func:`planner_problems`) and left out of the lists: it
breaks only what selects it, which gets :class:`PluginError` (its ``traceback`` holds the
full one). The registry imports neither the planners nor the configs; the bases both sides
need live in :mod:`bapp.model.base`.
"""

from __future__ import annotations

import dataclasses
import enum
import traceback
import types
import typing
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any, Callable, Optional

from bapp.model.base import ConfigError, Planner, PlannerConfig

ENTRY_POINT_GROUP = "bapp.planners"


@dataclass(frozen=True)
class Look:
    """How the figures and the report show a planner."""

    label: str  # legend and table label, e.g. "BAPP-SIG"
    color: str  # matplotlib colour of its lines and cells
    abbrev: str  # one or two letters, for the ranking strings of the sensitivity figure


#: bapp's own planners, in the order figures draw them: their entry point and their look,
#: which the figure stage reads from here without importing the planners
BUILTINS: dict[str, tuple[str, Look]] = {
    "random": ("bapp.model.planners:RandomPlanner", Look("Random walk", "#7f7f7f", "R")),
    "std_itp": ("bapp.model.planners:StdItpPlanner", Look("Std-ITP", "#1f77b4", "I")),
    "sig": ("bapp.model.planners:SigPlanner", Look("BAPP-SIG", "#2ca02c", "S")),
    "tid": ("bapp.model.planners:TidPlanner", Look("BAPP-TID", "#d62728", "T")),
}


@dataclass(frozen=True)
class PlannerSpec:
    """One registered planner: what builds it, what configures it, how figures show it."""

    name: str  # the value of planner.name and of the `planner` results column
    planner: type  # a subclass of bapp.model.planners.Planner, built as planner(config, rng)
    config: type  # its PlannerConfig subclass: the keys it reads, their defaults and checks
    label: str  # legend and table label, e.g. "BAPP-SIG"
    color: str  # matplotlib colour of its lines and cells
    abbrev: str  # one or two letters, for the ranking strings of the sensitivity figure

    @property
    def keys(self) -> list[str]:
        """The config keys this planner reads (``name`` first)."""
        return [f.name for f in dataclasses.fields(self.config)]

    @property
    def look(self) -> Look:
        return Look(self.label, self.color, self.abbrev)


class PluginError(ConfigError):
    """A planner's entry point cannot be loaded: one line; ``traceback`` holds the full one."""

    def __init__(self, line: str, trace: str = "") -> None:
        super().__init__(line)
        self.traceback = trace


_SPECS: dict[str, PlannerSpec] = {}
_BROKEN: dict[str, PluginError] = {}
_entry_points: Optional[dict[str, EntryPoint]] = None


# ------------------------------------------------------------------ registering
def register_planner(*, name: str, config: type, label: Optional[str] = None, color: Optional[str] = None,
                     abbrev: Optional[str] = None) -> Callable[[type], type]:
    """Class decorator: register a Planner subclass under ``name`` with its config class.

    ``label``, ``color`` and ``abbrev`` are the planner's look in figures; bapp's own planners
    take theirs from :data:`BUILTINS`.
    """

    def register(cls: type) -> type:
        where = f"register_planner(name={name!r})"
        if not (isinstance(cls, type) and issubclass(cls, Planner)):
            raise TypeError(f"{where}: {cls!r} is not a subclass of bapp.model.planners.Planner")
        if not (isinstance(config, type) and issubclass(config, PlannerConfig) and dataclasses.is_dataclass(config)):
            raise TypeError(f"{where}: config={config!r} is not a PlannerConfig dataclass")
        check_defaults(name, config)
        if config().name != name:
            raise TypeError(f"{where}: {config.__name__}.name defaults to {config().name!r}; it must default "
                            "to the registered name")
        builtin = BUILTINS.get(name)
        if builtin is not None and builtin[0] != f"{cls.__module__}:{cls.__qualname__}":
            raise TypeError(f"{where}: the name of a planner of bapp itself ({builtin[0]})")
        old = _SPECS.get(name)
        if old is not None and (old.planner.__module__, old.planner.__qualname__) != (cls.__module__, cls.__qualname__):
            raise TypeError(f"{where}: already registered by {old.planner.__module__}.{old.planner.__qualname__}")
        look = builtin[1] if builtin is not None else None
        label_, color_, abbrev_ = (label or (look and look.label), color or (look and look.color),
                                   abbrev or (look and look.abbrev))
        for key, value in (("label", label_), ("color", color_), ("abbrev", abbrev_)):
            if not isinstance(value, str) or not value:
                raise TypeError(f"{where}: {key}={value!r}: must be a non-empty string")
        cls.name = name
        _SPECS[name] = PlannerSpec(name, cls, config, label_, color_, abbrev_)
        return cls

    return register


def check_defaults(name: str, config: type) -> None:
    """Refuse (ConfigError, one line naming the plug-in, the field and the value) a config class
    whose default does not have its field's declared type, e.g. ``walks: int = 64.5``: Hydra
    would otherwise fail on it with a long traceback wherever the class is turned into a schema."""
    try:
        hints = typing.get_type_hints(config)
    except Exception as exc:  # noqa: BLE001 - an annotation that does not resolve
        raise ConfigError(f"planner {name}: the annotations of {config.__name__} do not resolve "
                          f"({type(exc).__name__}: {exc})") from None
    for f in dataclasses.fields(config):
        if f.default is not dataclasses.MISSING:
            value = f.default
        elif f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
        else:
            raise ConfigError(f"planner {name}: {config.__name__}.{f.name} has no default; allowed: every "
                              "key of a planner config has a default")
        hint = hints.get(f.name, Any)
        if not _fits(value, hint):
            raise ConfigError(f"planner {name}: {config.__name__}.{f.name} defaults to {value!r}, which is not "
                              f"of its declared type {_type_name(hint)}")


def _fits(value: Any, hint: Any) -> bool:
    """Whether ``value`` has type ``hint`` as OmegaConf reads it (an int is a valid float)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any or isinstance(hint, typing.TypeVar):
        return True
    if hint is type(None) or hint is None:
        return value is None
    if origin is typing.Union or (hasattr(types, "UnionType") and origin is types.UnionType):
        return any(_fits(value, a) for a in args)
    if origin is typing.Literal:
        return value in args
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin in (list, tuple, typing.Sequence) or hint in (list, tuple):
        if not isinstance(value, (list, tuple)):
            return False
        if origin is tuple:
            item = args[0] if len(args) == 2 and args[1] is Ellipsis else Any
        else:
            item = args[0] if args else Any
        return all(_fits(v, item) for v in value)
    if origin is dict or hint is dict:
        return isinstance(value, dict)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return isinstance(value, hint)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return isinstance(value, hint)
    return True  # a type this check does not know: Hydra judges it


def _type_name(hint: Any) -> str:
    return hint.__name__ if isinstance(hint, type) else str(hint).replace("typing.", "")


# ------------------------------------------------------------------ finding and loading
def _entry_point_table() -> dict[str, EntryPoint]:
    """bapp's own planners, then the installed entry points of ``bapp.planners`` by name (read
    once; nothing is imported)."""
    global _entry_points
    if _entry_points is None:
        table = {n: EntryPoint(n, target, ENTRY_POINT_GROUP) for n, (target, _) in BUILTINS.items()}
        for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
            if ep.name in BUILTINS:
                if ep.value != BUILTINS[ep.name][0]:
                    _BROKEN.setdefault(f"{ep.name} = {ep.value}", PluginError(
                        f"entry point {ep.name} = {ep.value} of group {ENTRY_POINT_GROUP}: {ep.name} is a planner "
                        "of bapp itself; allowed: another name"))
                continue
            table.setdefault(ep.name, ep)
        _entry_points = table
    return _entry_points


def known_names() -> tuple[str, ...]:
    """Every planner name there is an entry point for, loaded or not (nothing is imported)."""
    return tuple(dict.fromkeys([*_entry_point_table(), *_SPECS]))


def _load(name: str) -> PlannerSpec:
    spec = _SPECS.get(name)
    if spec is not None:
        return spec
    if name in _BROKEN:
        raise _BROKEN[name]
    ep = _entry_point_table()[name]
    where = f"planner {name} (entry point {name} = {ep.value})"
    try:
        obj = ep.load()
    except Exception as exc:  # noqa: BLE001 - a broken plug-in is named, not a traceback
        reason = str(exc).splitlines()[0] if str(exc) else ""
        if isinstance(exc, ConfigError):
            what = reason.removeprefix(f"planner {name}: ")
        else:
            what = f"{type(exc).__name__}: {reason}"
        _BROKEN[name] = PluginError(f"{where} cannot be loaded: {what}", traceback.format_exc())
        raise _BROKEN[name] from None
    spec = _SPECS.get(name)
    if spec is None or spec.planner is not obj:
        _BROKEN[name] = PluginError(f"{where} cannot be loaded: not a class registered with bapp.model.registry.register_planner"
                                    f"(name={name!r}, ...); allowed: a registered Planner subclass")
        raise _BROKEN[name]
    return spec


def planner_spec(name: str, key: str = "planner.name") -> PlannerSpec:
    """The registered planner ``name``, its entry point loaded if need be.

    A ConfigError naming ``key`` and the allowed names for an unknown name; a
    :class:`PluginError` (one line) for a planner whose entry point cannot be loaded.
    """
    if isinstance(name, str) and name in _SPECS:
        return _SPECS[name]
    if not isinstance(name, str) or name not in known_names():
        allowed = [n for n in known_names() if n not in _BROKEN]
        raise ConfigError(f"{key}={name!r}: must be one of {', '.join(allowed)}")
    return _load(name)


def planner_specs() -> list[PlannerSpec]:
    """Every planner that can be loaded, bapp's own first; the broken ones are left out (see
    :func:`planner_problems`)."""
    out = []
    for name in known_names():
        try:
            out.append(_load(name))
        except PluginError:
            pass
    return out


def planner_names() -> tuple[str, ...]:
    return tuple(s.name for s in planner_specs())


def planner_problems() -> dict[str, str]:
    """Each planner entry point that cannot be loaded, with its one-line reason (every entry
    point is tried)."""
    planner_specs()
    return {name: str(err) for name, err in _BROKEN.items()}


def broken_names() -> set[str]:
    """The planners found broken so far (nothing is loaded for this)."""
    return set(_BROKEN)


def look(name: str) -> Optional[Look]:
    """How the figures show planner ``name``: bapp's own from :data:`BUILTINS` (nothing is
    imported); another package's from its registration (its entry point is loaded); None for a
    name no installed package provides or one that cannot be loaded."""
    if name in BUILTINS:
        return BUILTINS[name][1]
    if name in _SPECS:
        return _SPECS[name].look
    if name not in _entry_point_table():
        return None
    try:
        return _load(name).look
    except PluginError:
        return None


def describe_configs() -> str:
    return ", ".join(f"{s.name}: {s.config.__name__}" for s in planner_specs())


def make_config(name: str, **keys) -> PlannerConfig:
    """The validated config of planner ``name`` with ``keys`` changed from their defaults."""
    spec = planner_spec(name)
    for key, value in keys.items():
        if key not in spec.keys:
            raise ConfigError(f"planner.{key}={value!r}: unknown key for planner {name}; "
                              f"allowed: {', '.join(spec.keys)}")
    return spec.config(**{**keys, "name": name}).validate()


def make_planner(cfg: PlannerConfig, rng) -> Planner:
    """Build the planner ``cfg.name`` from its validated config and its random generator."""
    spec = planner_spec(getattr(cfg, "name", None))
    if not isinstance(cfg, spec.config):
        raise ConfigError(f"planner={cfg!r}: planner {spec.name} is configured by {spec.config.__name__}")
    return spec.planner(cfg.validate(), rng)
