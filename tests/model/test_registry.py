"""The planner registry: lazy entry points, broken plug-ins recorded, config defaults typed."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint
from typing import List, Optional

import pytest

from bapp.model import registry
from bapp.model.base import ConfigError, Planner, PlannerConfig
from conftest import subprocess_env


def test_listing_names_imports_no_planner_and_one_name_loads_only_it():
    code = ("import sys; from bapp.model import registry; names = registry.known_names(); "
            "assert 'bapp.model.planners' not in sys.modules, 'listed'; "
            "print(names, registry.look('tid')); assert 'bapp.model.planners' not in sys.modules, 'look'; "
            "registry.planner_spec('tid'); print('bapp.model.planners' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], env=subprocess_env(), capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split("\n")[0].startswith("('random', 'std_itp', 'sig', 'tid'")
    assert p.stdout.split("\n")[1] == "True"


def test_the_builtin_looks_are_those_the_planners_register():
    for spec in registry.planner_specs():
        if spec.name in registry.BUILTINS:
            target, look = registry.BUILTINS[spec.name]
            assert f"{spec.planner.__module__}:{spec.planner.__qualname__}" == target
            assert spec.look == look


@pytest.mark.parametrize("annotation, default, ok", [
    (int, 64, True), (int, 64.5, False), (int, True, False), (float, 3, True), (float, "x", False),
    (bool, 1, False), (str, "a", True), (Optional[float], None, True), (Optional[int], 0.5, False),
    (List[float], [1, 2.5], True), (List[float], [1, "a"], False), (List[int], 3, False),
])
def test_a_config_default_must_have_its_declared_type(annotation, default, ok):
    fields = [("name", str, field(default="typed")),
              ("walks", annotation, field(default_factory=lambda: default) if isinstance(default, list)
               else field(default=default))]
    cls = dataclasses.make_dataclass("TypedConfig", fields, bases=(PlannerConfig,))
    if ok:
        registry.check_defaults("typed", cls)
    else:
        with pytest.raises(ConfigError) as info:
            registry.check_defaults("typed", cls)
        assert str(info.value) == (f"planner typed: TypedConfig.walks defaults to {default!r}, which is not of its "
                                   f"declared type {registry._type_name(annotation)}")


def test_a_broken_entry_point_is_recorded_and_left_out_of_the_lists(monkeypatch):
    table = dict(registry._entry_point_table())
    table["ghost"] = EntryPoint("ghost", "a_module_that_is_not_installed:Ghost", registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "_entry_points", table)
    monkeypatch.setattr(registry, "_BROKEN", {})
    assert "ghost" in registry.known_names()
    assert "ghost" not in registry.planner_names() and "tid" in registry.planner_names()
    problems = registry.planner_problems()
    assert list(problems) == ["ghost"]
    assert problems["ghost"] == ("planner ghost (entry point ghost = a_module_that_is_not_installed:Ghost) cannot be "
                                 "loaded: ModuleNotFoundError: No module named 'a_module_that_is_not_installed'")
    with pytest.raises(registry.PluginError) as info:
        registry.planner_spec("ghost")
    assert "a_module_that_is_not_installed" in info.value.traceback
    assert registry.look("ghost") is None
    with pytest.raises(ConfigError, match=r"planner.name='astar': must be one of random, std_itp, sig, tid$"):
        registry.planner_spec("astar")


def test_registering_checks_the_class_its_config_and_the_builtin_names():
    @dataclass
    class OddConfig(PlannerConfig):
        name: str = "odd"

    with pytest.raises(TypeError, match="not a subclass of bapp.model.planners.Planner"):
        registry.register_planner(name="odd", config=OddConfig, label="O", color="#000", abbrev="O")(object)
    with pytest.raises(TypeError, match="the name of a planner of bapp itself"):
        @dataclass
        class TidLike(PlannerConfig):
            name: str = "tid"

        registry.register_planner(name="tid", config=TidLike, label="T", color="#000", abbrev="T")(
            type("Fake", (Planner,), {}))
    with pytest.raises(TypeError, match="label=None: must be a non-empty string"):
        registry.register_planner(name="odd", config=OddConfig)(type("Odd", (Planner,), {}))
    assert "odd" not in registry.known_names()
