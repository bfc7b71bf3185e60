"""The seams of issue 22 as a new contributor reads them (items 1-4): parts that need
nothing from ``scenario/``, the warning's way as its docstring tells it, no traffic code
without traffic, results apart from their summaries, and the linearisation handed only
what the engine hands the law."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("import_layers", ROOT / "tools" / "import_layers.py")
layers = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("import_layers", layers)
_spec.loader.exec_module(layers)


@pytest.fixture(scope="module")
def graph():
    return layers.imports(layers.modules())


def _reach(graph, start: str) -> set[str]:
    """Every module ``start`` imports, directly or through others."""
    seen, todo = set(), [start]
    while todo:
        for m in graph.get(todo.pop(), ()):
            if m not in seen:
                seen.add(m)
                todo.append(m)
    return seen


@pytest.mark.parametrize(
    "contract",
    ["v2xsafety.comm.models.base", "v2xsafety.control.laws.base", "v2xsafety.context",
     "v2xsafety.params"],
)  # fmt: skip
def test_a_plugin_part_needs_nothing_from_scenario(graph, contract):
    """What a user's law or delivery model subclasses or imports reaches no scenario/."""
    bad = sorted(m for m in _reach(graph, contract) if m.startswith("v2xsafety.scenario"))
    assert not bad, f"{contract} reaches {bad}"


def test_the_params_sections_do_not_import_their_registry(graph):
    assert "v2xsafety.comm.models" not in _reach(graph, "v2xsafety.comm.params")
    assert "v2xsafety.control.laws" not in _reach(graph, "v2xsafety.control.params")


def test_results_and_summaries_do_not_import_each_other(graph):
    assert "v2xsafety.experiments.result" not in _reach(graph, "v2xsafety.experiments.summary")


def test_no_part_takes_the_scenario():
    """Each built-in delivery model and law receives its own params (and the engine's
    data), never a ``scenario`` argument; the lead's program is built from [lead]."""
    from v2xsafety.comm.models import delivery_model, scheme_names
    from v2xsafety.control.laws import get_law, law_names
    from v2xsafety.scenario.lead import LeadParams, lead_program_of

    for name in scheme_names():
        model = delivery_model(name)
        for meth in ("draw_warned", "expected_delay_s", "configured"):
            args = inspect.signature(getattr(model, meth)).parameters
            assert "scenario" not in args, (name, meth)
    for name in law_names():
        law = get_law(name)
        assert list(inspect.signature(law.pack).parameters)[:2] != ["scenario"], name
        assert not law.legacy, name
    assert list(inspect.signature(lead_program_of).parameters) == ["p", "lead_decel_mps2"]
    assert lead_program_of(LeadParams(), 5.0) is not None


def test_the_warning_way_docstring_is_short_and_names_real_code():
    """The ten-line path of the warning (experiments/warning.py) names functions that
    exist, in the modules it says, and simulate_platoon calls the first of them."""
    w = importlib.import_module("v2xsafety.experiments.warning")
    doc = w.__doc__.strip().splitlines()
    assert len(doc) <= 13, len(doc)
    text = " ".join(doc)
    for dotted in ("traffic.coupling.queue_draws", "comm.delivery.sample_delivery"):
        mod, _, attr = f"v2xsafety.{dotted}".rpartition(".")
        assert dotted in text and hasattr(importlib.import_module(mod), attr), dotted
    for name in ("event_steps", "resolve_model", "warning_delivery"):
        assert hasattr(w, name), name
    assert "run_kernel" in text and "draw_warned" in text
    src = inspect.getsource(importlib.import_module("v2xsafety.experiments.platoon"))
    assert re.search(r"\bwarning_delivery\(", src) and re.search(r"\bevent_steps\(", src)


def test_without_traffic_the_traffic_code_is_never_imported():
    """Run NC, V2I and SV2I and the bounds with ``traffic.source = "constant"``: only the
    [traffic] section (traffic/params.py) is loaded, no coupling, queue or SUMO code."""
    code = (
        "import sys\n"
        "from v2xsafety.scenario import load_scenario\n"
        "from v2xsafety.experiments import simulate_platoon\n"
        "from v2xsafety.analysis.bounds import scenario_bounds\n"
        "sc = load_scenario('scenarios/case2.toml')\n"
        "for s in ('NC', 'V2I', 'SV2I'):\n"
        "    simulate_platoon(sc, scheme=s, n_runs=3, warn=False)\n"
        "scenario_bounds(sc)\n"
        "print(sorted(m for m in sys.modules if m.startswith('v2xsafety.traffic')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "['v2xsafety.traffic', 'v2xsafety.traffic.params']"


@pytest.mark.parametrize("law_name", ["consensus", "acc", "cacc"])
def test_numeric_jacobian_gets_what_the_engine_hands_the_law(law_name):
    """The new form (own section, engine context, [controller], W, theta, lengths) equals
    the scenario form of before issue 22 bit for bit; the old form warns."""
    from dataclasses import replace

    from v2xsafety.control import linear as L
    from v2xsafety.control.consensus import adjacency
    from v2xsafety.control.laws import get_law
    from v2xsafety.control.laws.base import N_OBS
    from v2xsafety.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios/case2.toml", [f"controller.law={law_name}"])
    law, n = get_law(law_name), 5
    W = adjacency(n, sc.controller.topology)
    ctx = replace(sc.engine_context(), n_vehicles=n)
    lengths = L.string_lengths(sc, n)
    new = L.numeric_jacobian(law, law.own_params(sc), ctx, sc.controller, W, 0.0, 1.2, 23.6,
                             "test", lengths=lengths, row=law.row(sc))  # fmt: skip
    with pytest.warns(DeprecationWarning, match="numeric_jacobian"):
        old = L.numeric_jacobian(law, sc, n, W, 0.0, 1.2, 23.6, "test")
    np.testing.assert_array_equal(new, old)
    assert new.shape == (n, n, N_OBS) and np.any(new != 0.0)
    if not law.legacy and ctx.n_vehicles == sc.platoon.n_vehicles:
        own = L.numeric_jacobian(law, law.own_params(sc), ctx, sc.controller, W, 0.0, 1.2,
                                 23.6, "test", lengths=lengths)  # fmt: skip
        np.testing.assert_array_equal(own, new)  # pack(params, ctx): the same row
