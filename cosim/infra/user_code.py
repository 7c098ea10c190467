"""Import what a scenario names in a user's module (``module:name``), the scenario's folder first
on the import path: a state-space system function (read at load) and a controller class (loaded by
the assembly). Any error the user's module raises on import is bad input, one line naming the key.
"""

import contextlib
import importlib
import sys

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


def load_object(ref, folder, source, key):
    """The object ``module:name`` names (the scenario's folder on the path); ScenarioError if
    not."""
    module_name, _, name = ref.partition(":")
    if not module_name or not name:
        raise ScenarioError(source, key, f"{ref!r} is not 'module:name'")
    try:
        with _on_path(folder):
            module = importlib.import_module(module_name)
    except Exception as exc:  # a user's module: any error it raises on import is bad input
        raise ScenarioError(
            source, key, f"cannot import {module_name!r}: {type(exc).__name__}: {exc}"
        ) from None
    obj = module
    for part in name.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise ScenarioError(source, key, f"module {module_name!r} has no {name!r}")
    return obj
