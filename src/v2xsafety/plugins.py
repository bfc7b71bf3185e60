"""User parts (control laws, delivery models) loaded from outside the package.

A plugin is any importable Python module that registers parts when it is imported,
with :func:`v2xsafety.control.laws.register_law` or
:func:`v2xsafety.comm.models.register_delivery_model`.  A part sees only its own
section and the engine context (:class:`v2xsafety.context.EngineContext`), so a plugin
needs nothing from :mod:`v2xsafety.scenario`.  It is loaded

* from Python: just import it before building the scenario;
* on the command line: ``v2xsafety --plugin my_laws run ...`` (repeatable; a module name
  on ``sys.path`` or a path to a ``.py`` file);
* for every process (Dask workers included): the environment variable
  ``V2XSAFETY_PLUGINS`` (comma-separated module names or files), or an installed
  distribution's entry point in the group ``v2xsafety.plugins``.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import os
import sys
from pathlib import Path

from v2xsafety.errors import InputError

__all__ = ["load_plugin", "load_plugins", "ENV_VAR", "ENTRY_POINT_GROUP"]

ENV_VAR = "V2XSAFETY_PLUGINS"
ENTRY_POINT_GROUP = "v2xsafety.plugins"
_loaded: set[str] = set()


def load_plugin(spec: str) -> None:
    """Import one plugin: a module name, or a path to a ``.py`` file."""
    spec = spec.strip()
    if not spec or spec in _loaded:
        return
    try:
        if spec.endswith(".py") or os.sep in spec:
            path = Path(spec)
            if not path.is_file():
                raise InputError(f"plugin {spec!r} does not exist")
            name = f"v2xsafety_plugin_{path.stem}"
            mod_spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(mod_spec)  # type: ignore[arg-type]
            sys.modules[name] = module
            mod_spec.loader.exec_module(module)  # type: ignore[union-attr]
        else:
            importlib.import_module(spec)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - a user's module may raise anything
        raise InputError(
            f"plugin {spec!r} cannot be imported: {type(exc).__name__}: {exc}"
        ) from None
    _loaded.add(spec)


def load_plugins(specs: list[str] | tuple[str, ...] = ()) -> None:
    """Import the given plugins, those of ``V2XSAFETY_PLUGINS`` and the entry points."""
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.value not in _loaded:
            try:
                ep.load()
            except Exception as exc:  # noqa: BLE001
                raise InputError(
                    f"plugin entry point {ep.name!r} ({ep.value}) cannot be loaded: {exc}"
                ) from None
            _loaded.add(ep.value)
    for spec in os.environ.get(ENV_VAR, "").split(","):
        load_plugin(spec)
    for spec in specs:
        load_plugin(spec)
