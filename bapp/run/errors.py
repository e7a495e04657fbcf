"""One line for every bad input: the key, the value and what is allowed.

Hydra, OmegaConf and bapp's own validation each word their errors differently, with
tracebacks and several lines; :func:`error_line` turns any of them into the single line
``bapp-run`` prints after ``bapp-run: error:``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import re
import sys
import traceback
import typing
import warnings
from pathlib import Path
from typing import Any, Optional

from hydra.errors import MissingConfigException
from omegaconf.errors import OmegaConfBaseException

from bapp.run import launchers
from bapp.model import registry
from bapp.run.appconfig import AppConfig
from bapp.model.config import ConfigError, PlannerConfig
from bapp.run.schema import ForeignFileWarning

PROG = "bapp-run"


def known_keys() -> list[str]:
    keys: list[str] = []

    def walk(cls, prefix):
        if cls is PlannerConfig:  # every key some registered planner reads
            keys.extend(dict.fromkeys(f"{prefix}{k}" for s in registry.planner_specs() for k in s.keys))
            return
        for f in dataclasses.fields(cls):
            t = f.default_factory() if f.default_factory is not dataclasses.MISSING else None  # type: ignore[misc]
            if dataclasses.is_dataclass(t):
                walk(type(t), f"{prefix}{f.name}.")
            else:
                keys.append(prefix + f.name)

    walk(AppConfig, "")
    return keys


def _allowed(key: str) -> str:
    """What the schema allows for a dotted key, in words."""
    cls: Any = AppConfig
    hint: Any = None
    element = key.endswith("]")
    for part in key.split("."):
        part = part.split("[", 1)[0]
        hints = typing.get_type_hints(cls) if dataclasses.is_dataclass(cls) else {}
        if cls is PlannerConfig:  # the keys of the planners' own config classes
            hints = {k: v for s in registry.planner_specs() for k, v in typing.get_type_hints(s.config).items()}
        if part not in hints:
            return "a value of the schema's type"
        hint = hints[part]
        cls = hint
    text = str(hint).replace("typing.", "")
    if element and text.startswith("List["):
        text = text[5:-1]
    optional = "Optional" in text or "None" in text
    for name, words in (("List[float]", "a list of numbers"), ("List[int]", "a list of integers"),
                        ("bool", "true or false"), ("int", "an integer"), ("float", "a number"),
                        ("str", "a string")):
        if name in text or text == f"<class '{name}'>":
            return words + (" or null" if optional else "")
    return text


def first_line(text: str) -> str:
    for line in str(text).splitlines():
        if line.strip():
            return line.strip()
    return str(text).strip()


def error_line(exc: BaseException, override: str | None = None) -> str:
    """One line naming the key, the value and what is allowed, for any config error."""
    return _shorten(_error_line(exc, override))


def _shorten(line: str, limit: int = 60) -> str:
    """Abbreviate very long words (a 300-character value is quoted twice by OmegaConf)."""
    return re.sub(r"[^\s'\",:=/]{%d,}" % (limit + 1),
                  lambda m: f"{m.group(0)[:limit // 2]}...({len(m.group(0))} chars)", line)


def _error_line(exc: BaseException, override: str | None = None) -> str:
    if isinstance(exc, ConfigError):
        return str(exc)
    if isinstance(exc, MissingConfigException) and exc.missing_cfg_file and exc.options is not None:
        group, _, name = exc.missing_cfg_file.rpartition("/")
        allowed = ", ".join(sorted(o for o in exc.options if not o.endswith("_schema")))
        return f"{group}={name}: no such {group} option; allowed: {allowed}" + launchers.missing_plugin_hint(name)
    # a key refused inside a config file (not an override) comes as the exception's context
    cause = exc if isinstance(exc, OmegaConfBaseException) else (exc.__cause__ or exc.__context__)
    if isinstance(cause, OmegaConfBaseException):
        okey = override.split("=", 1)[0].lstrip("+~") if override else None
        key = okey or cause.full_key or "?"
        msg = first_line(cause.msg or str(cause))
        spec = next((p for p in registry.planner_specs() if p.config is getattr(cause, "object_type", None)), None)
        if spec is not None and ("not in struct" in msg or "not in '" in msg):
            where = f"{key}={override.split('=', 1)[1]}" if override and "=" in override else key
            m = re.match(r"In '([^']+)'", str(exc))
            where += f" (in {m.group(1)})" if m else ""
            return f"{where}: unknown key for planner {spec.name}; allowed: {', '.join(spec.keys)}"
        if "not in struct" in msg or "not in '" in msg or type(cause).__name__ == "ConfigKeyError":
            near = difflib.get_close_matches(key, known_keys(), n=3)
            hint = f"; did you mean {', '.join(near)}?" if near else "; see `bapp-run --cfg job` for every key"
            return f"{key}: unknown config key{hint}"
        value = override.split("=", 1)[1] if override and "=" in override else cause.value
        return f"{key}={value}: {msg}; allowed: {_allowed(key)}"
    text = first_line(str(exc))
    m = re.match(r"Multiple values for (\S+)\. To override a value use 'override \S+: (.*)'", text)
    if m:  # `+planner=tid`: Hydra's advice is for a YAML defaults list, not a command line
        group, value = m.groups()
        return (f"+{group}={value}: {group} already has a value; allowed: {group}={value} "
                "(without +) to replace it")
    m = re.match(r"(\S+) appears more than once in the final defaults list", text)
    if m:
        return f"{m.group(1)}: chosen more than once (e.g. +{m.group(1)}=... twice); allowed: once"
    if override and override not in text:
        text = f"{override}: {text}"
    return text


def guess_override(exc: BaseException, overrides: list[str]) -> Optional[str]:
    """The override an error is about, when the error names its key."""
    cause = exc.__cause__ if not isinstance(exc, OmegaConfBaseException) else exc
    key = getattr(cause, "full_key", None)
    text = str(exc)
    for line in reversed(overrides):  # the last override of a key is the one that counts
        k = line.split("=", 1)[0].lstrip("+~")
        if (key and k == key) or f"'{line}'" in text or f"'{k}'" in text:
            return line
    return None


@contextlib.contextmanager
def one_line_warnings(prog: str = PROG):
    """Show a ForeignFileWarning (a damaged or foreign file in results_dir) as one line, once,
    ``<prog>: warning: <message>`` (bapp-run and bapp-figures word them alike)."""
    seen: set[str] = set()
    original = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, ForeignFileWarning):
            text = f"{prog}: warning: {' '.join(str(message).split())}"
            if text not in seen:
                seen.add(text)
                print(text, file=sys.stderr, flush=True)
        else:
            original(message, category, filename, lineno, file, line)

    with warnings.catch_warnings():
        warnings.simplefilter("always", ForeignFileWarning)
        warnings.showwarning = show
        yield


def log_traceback(path: Optional[Path], header: str) -> Optional[Path]:
    """Append the current exception's traceback to ``path``; return it, or None if that failed."""
    if path is None:
        return None
    try:
        with open(path, "a") as fh:
            fh.write(f"{header}\n{traceback.format_exc()}\n")
    except OSError:
        return None
    return path


#: environment switches that make bapp-run print the full traceback behind a one-line error
#: (HYDRA_FULL_ERROR is Hydra's own; both are honoured)
DEBUG_SWITCHES = ("BAPP_DEBUG", "HYDRA_FULL_ERROR")


def debug_enabled() -> bool:
    import os

    return any(os.environ.get(k, "") not in ("", "0") for k in DEBUG_SWITCHES)


def full_traceback(exc: BaseException) -> str:
    """The traceback behind a one-line error: the chain of ``exc`` (its suppressed contexts
    included) and, for a planner plug-in that could not be loaded, the traceback of that
    import, which is where its author's bug is."""
    parts: list[str] = []
    seen: set[int] = set()
    e: Optional[BaseException] = exc
    chain = []
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        chain.append(e)
        e = e.__cause__ or e.__context__
    for e in reversed(chain):
        plugin = getattr(e, "traceback", "")
        if isinstance(plugin, str) and plugin:
            parts.append(plugin)
    parts.append("".join(traceback.format_exception(chain[-1])))
    return "\n".join(dict.fromkeys(parts))
