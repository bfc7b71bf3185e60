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

#: the circles on main when this test was written (issue 22 describes both)
KNOWN_CIRCLES: list[frozenset[str]] = [
    frozenset(P + m for m in (
        "comm.models", "comm.models.base", "comm.models.registry", "comm.params",
        "control.consensus", "control.laws", "control.laws.acc", "control.laws.aeb",
        "control.laws.base", "control.laws.cacc", "control.laws.consensus",
        "control.params", "cost", "scenario.schema",
    )),
]  # fmt: skip

#: the upward imports on main when this test was written
KNOWN_UPWARD: set[tuple[str, str]] = {
    (P + a, P + b)
    for a, b in (
        ("comm.models.base", "scenario.schema"),
        ("control.laws.base", "scenario.schema"),
        ("scenario.schema", "analysis.params"),
    )
}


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
