"""The package's import graph only gets better (issue 22, item 1).

``tools/import_layers.py`` reads every import of ``src/v2xsafety`` from the source.  The
circles and upward imports it finds today are listed below as known debt: a new circle, a
circle that grows, or a new upward import fails; so does a known entry that has gone
(remove it from the list, so that the list only shrinks).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("import_layers", ROOT / "tools" / "import_layers.py")
layers = importlib.util.module_from_spec(_spec)
sys.modules["import_layers"] = layers
_spec.loader.exec_module(layers)

P = "v2xsafety."

#: Circles and upward imports still allowed: none.  Issue 22 found two circles (the
#: 14-module one of the parts through comm.models, comm.params, control.laws,
#: control.params, control.consensus, cost and scenario.schema; experiments.platoon <->
#: experiments.summary) and seven upward imports; all are paid off.  Keep these empty.
KNOWN_CIRCLES: list[frozenset[str]] = []

KNOWN_UPWARD: set[tuple[str, str]] = set()


@pytest.fixture(scope="module")
def graph():
    return layers.imports(layers.modules())


def test_every_first_level_name_has_a_layer(graph):
    unknown = {m.split(".")[1] for m in graph if "." in m} - set(layers.LAYERS)
    assert not unknown, f"add these to tools/import_layers.py LAYERS: {sorted(unknown)}"


def test_no_new_circle(graph):
    for circle in layers.circles(graph):
        assert any(circle <= known for known in KNOWN_CIRCLES), (
            f"a new or larger import circle: {sorted(circle)}"
        )


def test_no_new_upward_import(graph):
    new = set(layers.upward(graph)) - KNOWN_UPWARD
    assert not new, f"imports from a lower layer to a higher one: {sorted(new)}"


def test_the_known_debt_is_still_there(graph):
    """A paid debt is struck from the lists above, so that they only shrink."""
    found = layers.circles(graph)
    gone = [sorted(k) for k in KNOWN_CIRCLES if not any(c == k for c in found)]
    assert not gone, f"these circles changed or went: update KNOWN_CIRCLES: {gone}"
    paid = KNOWN_UPWARD - set(layers.upward(graph))
    assert not paid, f"these upward imports went: remove them from KNOWN_UPWARD: {paid}"


def test_the_checker_sees_a_circle_and_an_upward_import():
    """The checker has teeth: a made-up graph with both is reported."""
    edges = {
        P + "vehicle.a": {P + "vehicle.b"},
        P + "vehicle.b": {P + "vehicle.a", P + "plots.c"},
        P + "plots.c": set(),
    }
    assert layers.circles(edges) == [frozenset({P + "vehicle.a", P + "vehicle.b"})]
    assert layers.upward(edges) == [(P + "vehicle.b", P + "plots.c")]


def test_the_checker_sees_an_import_by_name(tmp_path):
    """A registry that loads a built-in by its import string (``"pkg.mod:attr"``, what
    ``importlib.import_module`` is handed) depends on that module: the checker sees it,
    so the circle it closes is found (issue 22: v2i -> traffic -> comm.delivery ->
    comm.models -> v2i was invisible)."""
    pkg = tmp_path / "v2xsafety" / "comm"
    pkg.mkdir(parents=True)
    (tmp_path / "v2xsafety" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "registry.py").write_text('_BUILTIN = {"nc": "v2xsafety.comm.nc:NC"}\n')
    (pkg / "nc.py").write_text("from v2xsafety.comm.registry import _BUILTIN\n")
    (pkg / "doc.py").write_text('"""See v2xsafety.comm.nc for the model."""\n')
    edges = layers.imports(layers.modules(tmp_path))
    assert edges[P + "comm.registry"] == {P + "comm.nc"}
    assert edges[P + "comm.doc"] == set()  # prose naming a module is no import
    assert layers.circles(edges) == [frozenset({P + "comm.registry", P + "comm.nc"})]


def test_the_parts_do_not_import_the_scenario(graph):
    """Issue 22, item 2: no part module (vehicle, comm, control, traffic) imports
    ``v2xsafety.scenario``; the sections do not import the registries."""
    parts = ("vehicle", "comm", "control", "traffic")
    found = sorted(
        (a, b)
        for a, ts in graph.items()
        for b in ts
        if a.split(".")[1:2]
        and a.split(".")[1] in parts
        and b.startswith(P + "scenario")
        and (a, b) not in KNOWN_UPWARD
    )
    assert not found, f"parts importing the scenario: {found}"
    for section in ("comm.params", "control.params"):
        assert not {m for m in graph[P + section] if ".models" in m or ".laws" in m}


def test_the_checker_sees_through_the_facade_and_the_lazy_maps(tmp_path):
    """Issue 22 review, item 3: ``from v2xsafety import Scenario`` inside a function of
    a part is an upward import to the scenario layer: the name is followed through the
    root's lazy map (``_lazy.attach``) and the sub-package's re-export to the module
    that defines it; the root itself is the top layer (the façade)."""
    root = tmp_path / "v2xsafety"
    for d in ("comm", "scenario"):
        (root / d).mkdir(parents=True)
        (root / d / "__init__.py").write_text("")
    (root / "_lazy.py").write_text("def attach(package, submodules): ...\n")
    (root / "_cache.py").write_text("VERSION = '1'\n")
    (root / "__init__.py").write_text(
        "from v2xsafety import _cache, _lazy\n"
        "__version__ = _cache.VERSION\n"
        '__getattr__, _d, _n = _lazy.attach("v2xsafety", {"scenario": ["Scenario"]})\n'
    )
    (root / "scenario" / "__init__.py").write_text(
        "from v2xsafety.scenario.schema import Scenario\n"
    )
    (root / "scenario" / "schema.py").write_text("class Scenario: ...\n")
    (root / "comm" / "params.py").write_text(
        "def check(name):\n    from v2xsafety import Scenario\n    return Scenario\n"
    )
    (root / "comm" / "version.py").write_text("from v2xsafety import __version__\n")
    edges = layers.imports(layers.modules(tmp_path))
    assert edges[P + "comm.params"] == {P + "scenario.schema"}
    assert edges[P + "comm.version"] == {P + "_cache"}  # the root's name, from _cache
    assert P + "scenario.schema" in edges["v2xsafety"]  # the lazy map is a dependency
    assert (P + "comm.params", P + "scenario.schema") in layers.upward(edges)
    assert layers.layer("v2xsafety") == max(layers.LAYERS.values())


def test_a_facade_import_planted_in_the_real_tree_fails(tmp_path):
    """The same import planted in a copy of the real ``comm/params.py`` is reported."""
    import shutil

    shutil.copytree(ROOT / "src" / "v2xsafety", tmp_path / "v2xsafety",
                    ignore=shutil.ignore_patterns("__pycache__", "*.so", "data"))  # fmt: skip
    params = tmp_path / "v2xsafety" / "comm" / "params.py"
    params.write_text(
        params.read_text() + "\n\ndef _planted():\n    from v2xsafety import Scenario\n"
    )
    rep = layers.report(tmp_path)
    assert ["v2xsafety.comm.params", "v2xsafety.scenario.schema"] in rep["upward"]
