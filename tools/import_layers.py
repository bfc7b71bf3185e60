"""The import graph of ``src/v2xsafety``: its circles and the imports that run up a layer.

Every ``import`` and ``from ... import`` of the package is read from the source (module
level and inside functions alike: a deferred import is still a dependency), without
importing anything.  So is an import by name: a string constant that spells a package
module, ``"v2xsafety.comm.models.nc"`` or ``"v2xsafety.comm.models.nc:NC"`` (a registry
that loads its built-ins on first use, ``importlib.import_module``), is an edge too.
The layers, bottom up (docs/model.md, "Layers of the package"):

====  ==========================================================================
0     constants, errors, rng, params, context (what the engine hands a part) and the
      utilities (``_cache``, ``_lazy``, ``tables``, ``io``, ``progress``, ``outdir``)
1     the parts: ``vehicle``, ``comm``, ``control``, ``traffic``; ``cost``
2     ``scenario``
3     ``experiments``, ``analysis``
4     ``plots``
5     ``cli``, ``plugins``, and the package root ``v2xsafety`` itself: the façade
      (``v2xsafety.Scenario``, ``v2xsafety.load_scenario``, lazily attached)
====  ==========================================================================

A package's names are resolved to the module that defines them: ``from v2xsafety import
Scenario`` depends on ``v2xsafety.scenario.schema``, not on the root, whether the
package re-exports the name (``from .schema import Scenario``), attaches it lazily
(``_lazy.attach(__name__, {"schema": ["Scenario"]})``, PEP 562) or assigns it from a
submodule (``__version__ = _cache.VERSION``); the package itself depends on its lazily
attached modules too.  So a part importing the façade is an upward import, and a circle
through a lazy map is a circle.

An import from a module to one of a higher layer is *upward*.  A set of modules that
import each other, directly or through others, is a *circle* (a strongly connected
component of more than one module).  Usage::

    python tools/import_layers.py          # print the circles and the upward imports
    python tools/import_layers.py --json

``tests/test_import_layers.py`` fails on a circle or an upward import that is not in its
list of known ones (the debt of issue 22), and on a known one that has gone (so that the
list only shrinks).
"""

from __future__ import annotations

import argparse
import ast
import json
import re
import sys
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "v2xsafety"

#: layer of each first-level name under the package (the root itself is layer 0)
LAYERS: dict[str, int] = {
    "constants": 0, "errors": 0, "rng": 0, "params": 0, "context": 0,
    "_lazy": 0, "_cache": 0, "_simd": 0, "tables": 0, "io": 0, "progress": 0, "outdir": 0,
    "vehicle": 1, "comm": 1, "control": 1, "traffic": 1, "cost": 1,
    "scenario": 2,
    "experiments": 3, "analysis": 3,
    "plots": 4,
    "cli": 5, "plugins": 5,
}  # fmt: skip


def modules(src: Path = ROOT / "src") -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file of the package."""
    out = {}
    for path in sorted((src / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


#: a string constant naming a module of the package, optionally ``:attribute``
_IMPORT_STRING = re.compile(rf"^{PACKAGE}(\.[A-Za-z_]\w*)+(:[A-Za-z_]\w*)?$")


def _owner(name: str, mods: dict[str, Path]) -> str | None:
    """The module that defines dotted ``name`` (itself, or its nearest parent)."""
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def _from_base(node: ast.ImportFrom, package: str) -> str:
    """The absolute module name of ``from <base> import ...`` inside ``package``."""
    if node.level:
        base = package.split(".")[: len(package.split(".")) - node.level + 1]
        return ".".join(base + ([node.module] if node.module else []))
    return node.module or ""


def _attach_map(call: ast.Call, mod: str) -> dict[str, str]:
    """``name -> module`` of a ``_lazy.attach(package, {sub: [names]})`` call (else {})."""
    fn = call.func
    fname = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", "")
    if fname != "attach" or len(call.args) < 2 or not isinstance(call.args[1], ast.Dict):
        return {}
    pkg = call.args[0]
    if isinstance(pkg, ast.Constant) and isinstance(pkg.value, str):
        pkg = pkg.value
    elif isinstance(pkg, ast.Name) and pkg.id == "__name__":
        pkg = mod
    else:
        return {}
    out = {}
    for key, names in zip(call.args[1].keys, call.args[1].values, strict=True):
        if isinstance(key, ast.Constant) and isinstance(names, ast.List | ast.Tuple):
            for n in names.elts:
                if isinstance(n, ast.Constant) and isinstance(n.value, str):
                    out[n.value] = f"{pkg}.{key.value}.{n.value}"
    return out


def facades(mods: dict[str, Path]) -> dict[str, dict[str, str]]:
    """Package -> {name: dotted name it stands for}: the names each package's
    ``__init__`` re-exports (``from m import name``), attaches lazily (``_lazy.attach``)
    or assigns from a submodule it imported (``name = sub.attr``), read from its
    top-level statements."""
    out: dict[str, dict[str, str]] = {}
    for mod, path in mods.items():
        if path.name != "__init__.py":
            continue
        names: dict[str, str] = {}
        for node in ast.parse(path.read_text(), str(path)).body:
            if isinstance(node, ast.ImportFrom):
                base = _from_base(node, mod)
                for a in node.names:
                    names[a.asname or a.name] = f"{base}.{a.name}"
            elif isinstance(node, ast.Assign | ast.Expr):
                value = node.value
                if isinstance(value, ast.Call):
                    names.update(_attach_map(value, mod))
                elif (
                    isinstance(node, ast.Assign)
                    and isinstance(value, ast.Attribute)
                    and isinstance(value.value, ast.Name)
                    and value.value.id in names
                ):
                    for t in node.targets:
                        if isinstance(t, ast.Name):
                            names[t.id] = names[value.value.id]
        out[mod] = names
    return out


def _resolve(name: str, mods: dict[str, Path], fac: dict[str, dict[str, str]]) -> str | None:
    """The module defining dotted ``name``: a module itself, or a package's name followed
    through its re-exports and lazy maps (:func:`facades`) to the real module."""
    for _ in range(16):  # a re-export of a re-export ...; bounded against a loop
        if name in mods:
            return name
        pkg, _, attr = name.rpartition(".")
        target = fac.get(pkg, {}).get(attr)
        if target is None or target == name:
            break
        name = target
    return _owner(name, mods)


def imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the package modules it imports (each import read from the source).

    Names imported from a package are resolved to the module that defines them
    (:func:`facades`); a package depends on the modules it attaches lazily.
    """
    fac = facades(mods)
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for name, target in fac.get(mod, {}).items():
            owner = _resolve(target, mods, fac)
            if owner and owner != mod and target != f"{mod}.{name}":
                edges[mod].add(owner)  # a lazily attached (or re-exported) module
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                name = _from_base(node, package)
                # ``from pkg import sub`` imports the submodule when there is one, and
                # ``from pkg import Name`` the module that defines Name (a facade's)
                targets = [f"{name}.{a.name}" for a in node.names]
            elif (
                isinstance(node, ast.Constant)
                and isinstance(node.value, str)
                and _IMPORT_STRING.match(node.value)
                and node.value.partition(":")[0] in mods
            ):
                targets = [node.value.partition(":")[0]]  # an import by name
            for t in targets:
                if t == PACKAGE or t.startswith(PACKAGE + "."):
                    owner = _resolve(t, mods, fac)
                    if owner and owner != mod:
                        edges[mod].add(owner)
    return edges


#: layer of the package root, the façade (``v2xsafety.Scenario``): the top one
FACADE = max(LAYERS.values())


def layer(mod: str) -> int:
    """The layer of a module (:data:`LAYERS`); KeyError for a first-level name not listed."""
    parts = mod.split(".")
    return FACADE if len(parts) == 1 else LAYERS[parts[1]]


def circles(edges: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []
    counter = 0
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = set()
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.add(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        found.append(frozenset(comp))
    return sorted(found, key=lambda c: (-len(c), sorted(c)))


def upward(edges: dict[str, set[str]]) -> list[tuple[str, str]]:
    """The imports ``(importer, imported)`` from a lower layer to a higher one."""
    return sorted((a, b) for a, ts in edges.items() for b in ts if layer(b) > layer(a))


def report(src: Path = ROOT / "src") -> dict:
    """Circles and upward imports of the package under ``src``."""
    edges = imports(modules(src))
    return {
        "circles": [sorted(c) for c in circles(edges)],
        "upward": [list(e) for e in upward(edges)],
    }


def _print(lines: Iterable[str]) -> None:
    for line in lines:
        print(line)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--src", type=Path, default=ROOT / "src", help="the src directory")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    rep = report(args.src)
    if args.json:
        print(json.dumps(rep, indent=2))
        return 0
    _print(f"circle of {len(c)}: {', '.join(c)}" for c in rep["circles"])
    _print(f"upward: {a} -> {b} (layer {layer(a)} -> {layer(b)})" for a, b in rep["upward"])
    if not rep["circles"] and not rep["upward"]:
        print("no circles, no upward imports")
    return 0


if __name__ == "__main__":
    sys.exit(main())
