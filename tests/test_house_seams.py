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
    # the graph names the defining modules (comm.models.registry, not comm.models)
    for section, registry in (("comm.params", "comm.models"), ("control.params", "control.laws")):
        reached = _reach(graph, f"v2xsafety.{section}")
        assert not {m for m in reached if m.startswith(f"v2xsafety.{registry}")}, section


def test_the_scenario_takes_max_vehicles_from_the_constants(graph):
    """Issue 22: ``scenario/schema.py`` took a constant from ``cost.py``; it is in
    ``constants.py`` now, and ``cost`` re-exports the same value."""
    import v2xsafety.constants as constants
    import v2xsafety.cost as cost

    assert "v2xsafety.cost" not in graph["v2xsafety.scenario.schema"]
    assert "v2xsafety.constants" in graph["v2xsafety.scenario.schema"]
    assert cost.MAX_VEHICLES == constants.MAX_VEHICLES == 1000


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
        if law.builtin_code < 0:
            continue  # a plugin another test left registered: not a built-in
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


def test_the_traffic_coupling_takes_its_sections():
    """traffic/ (layer 1) gets [traffic], [comm], the seed and the runs, never the
    scenario; the old form (scenario, run_ids) gives the same numbers and warns."""
    from v2xsafety.scenario import load_scenario
    from v2xsafety.traffic import coupling

    for fn in (coupling.trace_arrival_rates, coupling.arrival_rates, coupling.queue_draws):
        assert list(inspect.signature(fn).parameters)[:3] == ["traffic", "comm", "seed"]
    sc = load_scenario(ROOT / "scenarios/case2.toml", ["comm.arrival_rate_hz=3.5"])
    ids = np.arange(7, 12)
    lam = coupling.arrival_rates(sc.traffic, sc.comm, sc.sim.seed, ids)
    assert lam.tolist() == [3.5] * 5  # traffic.source = "constant": comm.arrival_rate_hz
    q = coupling.queue_draws(sc.traffic, sc.comm, sc.sim.seed, ids)
    assert q.in_system is None and q.arrival_rate_hz.tolist() == [3.5] * 5
    with pytest.warns(DeprecationWarning, match=r"queue_draws\(scenario"):
        old = coupling.queue_draws(sc, ids)
    np.testing.assert_array_equal(old.arrival_rate_hz, q.arrival_rate_hz)
    with pytest.raises(TypeError, match="sections"):
        coupling.arrival_rates(sc.traffic)


def test_the_traffic_coupling_under_a_sumo_load_equals_the_old_form():
    pytest.importorskip("libsumo")
    from v2xsafety.scenario import load_scenario
    from v2xsafety.traffic import coupling

    sc = load_scenario(ROOT / "scenarios/case2.toml",
                       ["traffic.source=sumo", "traffic.duration_s=200", "traffic.warmup_s=50",
                        "traffic.queue_dynamics=transient"])  # fmt: skip
    ids = np.arange(40)
    new = coupling.queue_draws(sc.traffic, sc.comm, sc.sim.seed, ids)
    with pytest.warns(DeprecationWarning):
        old = coupling.queue_draws(sc, ids)
    np.testing.assert_array_equal(new.arrival_rate_hz, old.arrival_rate_hz)
    np.testing.assert_array_equal(new.in_system, old.in_system)
    trace = coupling.trace_arrival_rates(sc.traffic, sc.comm, sc.sim.seed)
    assert set(new.arrival_rate_hz.tolist()) <= set(
        coupling.arrival_rates(sc.traffic, sc.comm, sc.sim.seed, np.arange(0)).tolist()
        + trace.tolist()
    )


@pytest.mark.parametrize("law_name", ["consensus", "acc", "cacc", "aeb"])
def test_the_law_registry_helpers_take_the_law_and_its_section(law_name):
    """pack_law_row(law, params, ctx), spacing_policy_of(law, params, controller) and
    warning_response_of(law, params) equal their scenario forms (which warn), and the
    scenario layer's helpers (scenario/parts.py) unpack the scenario for them."""
    from v2xsafety.control import laws
    from v2xsafety.scenario import load_scenario, parts

    sc = load_scenario(ROOT / "scenarios/case2.toml", [f"controller.law={law_name}"])
    law = laws.get_law(law_name)
    own, ctx = law.own_params(sc), sc.engine_context()
    row = laws.pack_law_row(law, own, ctx)
    with pytest.warns(DeprecationWarning, match="pack_law_row"):
        np.testing.assert_array_equal(laws.pack_law_row(sc), row)
    with pytest.warns(DeprecationWarning, match="pack_law_row"):
        np.testing.assert_array_equal(laws.pack_law_row(sc, law=law_name.upper()), row)
    np.testing.assert_array_equal(parts.law_row(sc), row)
    np.testing.assert_array_equal(laws.pack_law_row(law_name, own, ctx), row)
    policy = laws.spacing_policy_of(law, own, sc.controller)
    with pytest.warns(DeprecationWarning, match="spacing_policy_of"):
        assert laws.spacing_policy_of(sc) == policy
    assert parts.law_spacing_policy(sc) == policy
    assert (policy is None) == (law_name == "aeb")
    response = laws.warning_response_of(law, own)
    with pytest.warns(DeprecationWarning, match="warning_response_of"):
        assert laws.warning_response_of(sc) == response
    assert parts.law_warning_response(sc) == response
    assert parts.law_warning_response(sc, law) == response
    with pytest.warns(DeprecationWarning):  # the old keyword, scenario=
        assert laws.warning_response_of(scenario=sc) == response
        assert laws.spacing_policy_of(scenario=sc) == policy
        np.testing.assert_array_equal(laws.pack_law_row(scenario=sc, law=law), row)
    with pytest.raises(TypeError, match="unexpected keyword"):
        laws.pack_law_row(law, own, ctx, law=law)


def test_a_legacy_law_is_unpacked_by_the_scenario_layer():
    """A law registered with pack(scenario) gets the scenario from scenario/parts.py; the
    typed helpers, which have no scenario to give it, refuse it by name."""
    from v2xsafety.control import laws
    from v2xsafety.control.laws.base import SpacingPolicy
    from v2xsafety.errors import InputError
    from v2xsafety.scenario import load_scenario, parts

    with pytest.warns(DeprecationWarning):
        old = laws.register_law(
            "seams_old", _gap_kernel(), replace=True,
            pack=lambda sc: [sc.controller.sample_time_s, 0.5],
            spacing=lambda sc: SpacingPolicy(sc.controller.standstill_spacing_m, 0.0),
        )  # fmt: skip
    try:
        sc = load_scenario(None, ["controller.law=seams_old"])
        assert parts.law_row(sc).tolist() == [sc.controller.sample_time_s, 0.5]
        assert parts.law_spacing_policy(sc).standstill_m == sc.controller.standstill_spacing_m
        with pytest.warns(DeprecationWarning, match="warning_response_of"):
            assert parts.law_warning_response(sc) == laws.warning_response_of(sc)
        assert "seams_old" in parts.law_warning_response(sc)  # it reads the trigger
        for call in (lambda: laws.pack_law_row(old, None, sc.engine_context()),
                     lambda: laws.spacing_policy_of(old, None, sc.controller),
                     lambda: laws.warning_response_of(old, None)):  # fmt: skip
            with pytest.raises(InputError, match="seams_old"):
                call()
    finally:
        laws.unregister_law("seams_old")


def _gap_kernel():
    from numba import njit

    from v2xsafety.control.laws.base import O_GAP

    @njit
    def kernel(i, obs, W, theta_i, row):
        return row[1] * (obs[i, O_GAP] - 10.0)

    return kernel
