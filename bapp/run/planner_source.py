"""The ``planner`` config group of ``bapp-run``: every registered planner under its own name.

A Hydra config source (scheme ``bapp-planners://``, put on every search path by
:class:`PlannerSearchPath`) answers for the group ``planner``: its options are the names of
the planner entry points (:func:`bapp.model.registry.known_names`, nothing imported), and
``planner=NAME`` loads that entry point only, then hands Hydra the planner's config class as
its schema (``OmegaConf.structured``), so ``planner=greedy``, ``-m planner=greedy,tid`` and a
preset's ``planner: greedy`` need no YAML and no search path. A plug-in may ship a YAML that
changes its defaults, ``conf/planner/<name>.yaml`` in the directory of the module its entry
point names; it is merged over the schema (its values are typed by it).

A plug-in that cannot be loaded breaks only a command that selects it: the others never
import it.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional

from hydra.core.object_type import ObjectType
from hydra.core.plugins import Plugins
from hydra.plugins.config_source import ConfigResult, ConfigSource
from hydra.plugins.search_path_plugin import SearchPathPlugin
from omegaconf import OmegaConf

from bapp.model import registry
from bapp.model.base import ConfigError

GROUP = "planner"
SCHEME = "bapp-planners"


def usable_names() -> list[str]:
    """The planner names to offer: every entry point, less those already found broken."""
    broken = registry.broken_names()
    return [n for n in registry.known_names() if n not in broken]


def unavailable_text() -> str:
    """Lines for the foot of ``--help``: each planner plug-in that cannot be loaded, and why."""
    problems = registry.planner_problems()
    if not problems:
        return ""
    lines = [f"  {name}: unavailable ({why.split(' cannot be loaded: ', 1)[-1]})" for name, why in problems.items()]
    return ("Planners that cannot be loaded (BAPP_DEBUG=1 bapp-run planner=NAME shows the traceback):\n"
            + "\n".join(lines) + "\n\n")


def shipped_yaml(spec: registry.PlannerSpec) -> Optional[Path]:
    """The YAML a planner's package ships for it, if any: ``conf/planner/<name>.yaml`` beside
    the module that defines the planner."""
    module = sys.modules.get(spec.planner.__module__)
    where = getattr(module, "__file__", None)
    if not where:
        return None
    path = Path(where).parent / "conf" / GROUP / f"{spec.name}.yaml"
    return path if path.is_file() else None


def planner_node(name: str):
    """The config node of ``planner=name``: its config class, with the shipped YAML merged in.
    A ConfigError (one line) when it cannot be built."""
    spec = registry.planner_spec(name, key=GROUP)
    try:
        node = OmegaConf.structured(spec.config)
    except Exception as exc:  # noqa: BLE001 - a config class Hydra cannot type: one line
        raise ConfigError(f"planner {name}: {spec.config.__name__} is not a valid config schema "
                          f"({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
    path = shipped_yaml(spec)
    if path is not None:
        try:
            values = OmegaConf.load(path)
            node = OmegaConf.merge(node, values)
        except Exception as exc:  # noqa: BLE001 - a bad shipped YAML: named
            raise ConfigError(f"planner {name}: {path}: {type(exc).__name__}: {str(exc).splitlines()[0]}") from None
    return node


class PlannerConfigSource(ConfigSource):
    """The group ``planner``: one config per planner entry point, loaded when selected."""

    def __init__(self, provider: str, path: str) -> None:
        super().__init__(provider=provider, path=path)

    @staticmethod
    def scheme() -> str:
        return SCHEME

    @staticmethod
    def _name(config_path: str) -> Optional[str]:
        group, _, name = config_path.strip("/").partition("/")
        if group != GROUP or not name or "/" in name:
            return None
        return name[: -len(".yaml")] if name.endswith(".yaml") else name

    def load_config(self, config_path: str) -> ConfigResult:
        name = self._name(config_path)
        return ConfigResult(config=planner_node(name), path=f"{SCHEME}://", provider="bapp",
                            header={"package": None})

    def available(self) -> bool:
        return True

    def is_group(self, config_path: str) -> bool:
        return config_path.strip("/") in ("", GROUP)

    def is_config(self, config_path: str) -> bool:
        name = self._name(config_path)
        return name is not None and name in registry.known_names()

    def list(self, config_path: str, results_filter: Optional[ObjectType]) -> List[str]:
        path = config_path.strip("/")
        if path == "":
            return [GROUP] if results_filter in (None, ObjectType.GROUP) else []
        if path == GROUP and results_filter in (None, ObjectType.CONFIG):
            return sorted(usable_names())
        return []


class PlannerSearchPath(SearchPathPlugin):
    """Puts the planner source on the search path of every composition of ``bapp-run``."""

    def manipulate_search_path(self, search_path) -> None:
        if not any(e.path == f"{SCHEME}://" for e in search_path.get_path()):
            search_path.append(provider="bapp", path=f"{SCHEME}://")


def install() -> None:
    """Register the source, the search-path plug-in and the help resolver with Hydra
    (idempotent)."""
    Plugins.instance().register(PlannerConfigSource)
    Plugins.instance().register(PlannerSearchPath)
    if not OmegaConf.has_resolver("bapp_unavailable_planners"):
        OmegaConf.register_new_resolver("bapp_unavailable_planners", unavailable_text)
