"""Import what a scenario names in a user's module (``module:name``), the scenario's folder first
on the import path: a state-space system function (read at load) and a controller class (loaded by
the assembly). Any error the user's module raises on import is bad input, one line naming the key;
so is anything a user's function or constructor raises when the harness calls it at load
(:func:`call_at_load`), ``sys.exit`` and a ``KeyboardInterrupt`` no signal raised included.
"""

import contextlib
import importlib
import sys

from cosim.infra import interrupts
from cosim.infra.errors import ScenarioError


@contextlib.contextmanager
def _on_path(folder):
    """The scenario's folder first on ``sys.path`` while a user's module is imported."""
    sys.path.insert(0, str(folder))
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            sys.path.remove(str(folder))


def _words(exc):
    if isinstance(exc, Exception):
        return f"{type(exc).__name__}: {exc}"
    return interrupts.described(exc)


def _raised(exc):
    """The words for what user code raised; a real interrupt is raised again."""
    if not isinstance(exc, Exception) and not interrupts.raised_by_code(exc):
        raise exc
    return _words(exc)


def call_at_load(fn, source, key, what):
    """``fn()`` (user code the harness calls before anything flies); whatever it raises but a real
    interrupt is a ScenarioError naming ``key`` (``what``: the call as the user wrote it)."""
    try:
        return fn()
    except BaseException as exc:
        raise ScenarioError(source, key, f"{what} raised {_raised(exc)}") from None


def load_object(ref, folder, source, key):
    """The object ``module:name`` names (the scenario's folder on the path); ScenarioError if
    not."""
    module_name, _, name = ref.partition(":")
    if not module_name or not name:
        raise ScenarioError(source, key, f"{ref!r} is not 'module:name'")
    try:
        with _on_path(folder):
            module = importlib.import_module(module_name)
    except BaseException as exc:  # a user's module: whatever it raises on import is bad input
        raise ScenarioError(source, key, f"cannot import {module_name!r}: {_raised(exc)}") from None
    obj = module
    for part in name.split("."):
        obj = call_at_load(lambda: getattr(obj, part, None), source, key, f"reading {ref}")
        if obj is None:
            raise ScenarioError(source, key, f"module {module_name!r} has no {name!r}")
    return obj
