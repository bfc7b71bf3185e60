"""Warning-delivery models as parts: the contract every registered model meets, the shared
fallback applied once, bit-identity of the built-ins with the pre-refactor implementation,
the registry's errors, and a user model (a plugin) through every command."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from tests.helpers import assert_input_error, run_cli
from v2xsafety.comm import CommParams, sample_delivery
from v2xsafety.comm.models import (
    DeliveryModel,
    delivery_model,
    register_delivery_model,
    scheme_colour,
    scheme_names,
    unregister_delivery_model,
)
from v2xsafety.errors import InputError
from v2xsafety.params import Params, param
from v2xsafety.rng import STREAM_USER, uniforms
from v2xsafety.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "delivery_reference.npz"


# --------------------------------------------------------------------------- test models
class Fixed(DeliveryModel):
    """Every follower warned after exactly 50 ms."""

    def draw_warned(self, comm, seed, runs, n_followers, **load):
        return np.full((runs.shape[0], n_followers), 0.05)


class Never(DeliveryModel):
    """Claims a warning but never delivers one: must equal NC for every follower."""

    def draw_warned(self, comm, seed, runs, n_followers, **load):
        return np.full((runs.shape[0], n_followers), np.inf)


class Jitter(DeliveryModel):
    """Plain NumPy, keyed draws: follower m warned at U(10, 90) ms of its own stream, and
    never with probability 0.2 (a per-follower, not broadcast, model)."""

    def draw_warned(self, comm, seed, runs, n_followers, **load):
        out = np.empty((runs.shape[0], n_followers))
        for m in range(1, n_followers + 1):
            u = uniforms(seed, runs, m, STREAM_USER, 0)
            lost = uniforms(seed, runs, m, STREAM_USER, 1) < 0.2
            out[:, m - 1] = np.where(lost, np.inf, 0.010 + 0.080 * u)
        return out


TEST_MODELS = {
    "FIXED50": Fixed("FIXED50", "tab:purple", "every follower warned after 50 ms"),
    "NeverW": Never("NeverW", "tab:brown", "never warns"),
    "JITTER": Jitter("JITTER", "tab:pink", "per-follower U(10, 90) ms, 20 % lost"),
}


@pytest.fixture(scope="module", autouse=True)
def _test_models():
    for m in TEST_MODELS.values():
        register_delivery_model(m)
    yield
    for name in TEST_MODELS:
        unregister_delivery_model(name)


# every model registered at collection (built-ins, installed plugins) and the test models
ALL_MODELS = list(dict.fromkeys([*scheme_names(), *TEST_MODELS]))


TRACE_FILE = ROOT / "tests" / "data" / "trace_small.csv"  # 200 delays for TRACE


def _comm(scheme: str, **kw) -> CommParams:
    if scheme.upper() == "TRACE":
        kw.setdefault("trace_file", str(TRACE_FILE))
    return CommParams(scheme=scheme, **kw)


# --------------------------------------------------------------------------- the contract
@pytest.mark.parametrize("name", ALL_MODELS)
@pytest.mark.parametrize("rt_model", ["fixed", "lognormal"])
def test_model_contract(name, rt_model):
    """Shape, dtype, values in [0, inf]; rows depend only on (seed, run)."""
    comm = _comm(name, reaction_time_model=rt_model, perfect_handover=False)
    model = delivery_model(name.lower())
    assert model.name == name and isinstance(model, DeliveryModel)
    assert isinstance(model.colour, str) and scheme_colour(name.upper()) == model.colour
    assert isinstance(model.description, str) and model.description
    runs = np.arange(40, dtype=np.int64)
    n_f = 3
    raw = model.draw_warned(
        comm, np.uint64(7), runs, n_f, arrival_rate_hz=np.full(40, 80.0), in_system=None
    )
    raw = np.asarray(raw)
    assert raw.shape == (40, n_f) and raw.dtype == np.float64
    assert not np.isnan(raw).any() and (raw >= 0.0).all()

    d = sample_delivery(comm, 7, runs, n_f)
    assert d.scheme == name
    assert d.informed_s.shape == d.warned_s.shape == (40, n_f)
    assert d.informed_s.dtype == d.warned_s.dtype == np.float64
    assert np.isfinite(d.informed_s).all() and (d.informed_s >= 0.0).all()
    assert not np.isnan(d.warned_s).any() and (d.warned_s >= 0.0).all()
    if not model.has_warning:
        assert not d.warned.any()
    # determinism by (seed, run): another batch size and order gives the same rows
    rng = np.random.default_rng(3)
    perm = rng.permutation(runs)[:17]
    d2 = sample_delivery(comm, 7, perm, n_f)
    np.testing.assert_array_equal(d2.informed_s, d.informed_s[perm])
    np.testing.assert_array_equal(d2.warned_s, d.warned_s[perm])
    one = sample_delivery(comm, 7, runs[5:6], n_f)
    np.testing.assert_array_equal(one.warned_s[0], d.warned_s[5])
    again = sample_delivery(comm, 7, runs, n_f)
    np.testing.assert_array_equal(again.informed_s, d.informed_s)
    other = sample_delivery(comm, 8, runs, n_f)
    if rt_model == "lognormal":
        assert not np.array_equal(other.informed_s, d.informed_s)


# --------------------------------------------------------------------------- shared parts
@pytest.mark.parametrize("rt_model", ["fixed", "lognormal"])
@pytest.mark.parametrize("perfect_handover", [True, False])
def test_never_warning_model_equals_nc(rt_model, perfect_handover):
    kw = dict(reaction_time_model=rt_model, perfect_handover=perfect_handover)
    runs = np.arange(300)
    nc = sample_delivery(_comm("NC", **kw), 11, runs, 4)
    never = sample_delivery(_comm("NeverW", **kw), 11, runs, 4)
    np.testing.assert_array_equal(never.informed_s, nc.informed_s)
    assert not never.warned.any() and not nc.warned.any()


def test_fallback_applied_once_along_the_string():
    """t_m = min(warned_m, t_{m-1} + RT_m): with RT = 20 ms and a 50 ms warning the
    followers act at 20, 40, 50, 50 ms (not RT added to the warning, nor twice)."""
    comm = _comm("FIXED50", reaction_time_s=0.02)
    d = sample_delivery(comm, 0, np.arange(5), 4)
    np.testing.assert_array_equal(d.warned_s, np.full((5, 4), 0.05))
    np.testing.assert_allclose(d.informed_s, np.tile([0.02, 0.04, 0.05, 0.05], (5, 1)))
    np.testing.assert_array_equal(d.warning_delay_s, np.full((5, 4), 0.05))
    # random RT: the recursion, checked against the NC reaction times
    kw = dict(reaction_time_model="lognormal", reaction_time_s=0.04)
    nc = sample_delivery(_comm("NC", **kw), 2, np.arange(200), 3).informed_s
    rt = np.diff(np.concatenate([np.zeros((200, 1)), nc], axis=1), axis=1)
    got = sample_delivery(_comm("JITTER", **kw), 2, np.arange(200), 3)
    prev = np.zeros(200)
    for m in range(3):
        want = np.minimum(got.warned_s[:, m], prev + rt[:, m])
        np.testing.assert_allclose(got.informed_s[:, m], want, rtol=0, atol=1e-15)
        prev = got.informed_s[:, m]


def test_range_and_handover_shared_by_every_model():
    runs = np.arange(500)
    off = sample_delivery(_comm("FIXED50", base_station_in_range=False), 1, runs, 3)
    nc = sample_delivery(_comm("NC"), 1, runs, 3)
    assert not off.warned.any()
    np.testing.assert_array_equal(off.informed_s, nc.informed_s)
    # the same followers miss the broadcast under every model (STREAM_HANDOVER keys)
    kw = dict(perfect_handover=False, handover_miss_prob=0.3)
    masks = [sample_delivery(_comm(s, **kw), 1, runs, 3).warned for s in ("FIXED50", "SV2I")]
    np.testing.assert_array_equal(masks[0], masks[1])
    assert 0.2 < 1.0 - masks[0].mean() < 0.4


def test_model_returning_bad_arrays_is_an_input_error():
    class Bad(DeliveryModel):
        def draw_warned(self, comm, seed, runs, n_followers, **load):
            return np.full((runs.shape[0], n_followers + 1), 0.05)

    class Neg(DeliveryModel):
        def draw_warned(self, comm, seed, runs, n_followers, **load):
            return np.full((runs.shape[0], n_followers), np.nan)

    for model in (Bad("BADSHAPE"), Neg("BADVALUE")):
        register_delivery_model(model)
        try:
            with pytest.raises(InputError, match=f"{model.name}.*comm.scheme"):
                sample_delivery(_comm(model.name), 0, np.arange(3), 2)
        finally:
            unregister_delivery_model(model.name)


def test_model_array_not_modified_by_handover_misses():
    shared = np.full((10, 2), 0.05)

    class Cached(DeliveryModel):
        def draw_warned(self, comm, seed, runs, n_followers, **load):
            return shared[: runs.shape[0], :n_followers]

    register_delivery_model(Cached("CACHED"))
    try:
        d = sample_delivery(
            _comm("CACHED", perfect_handover=False, handover_miss_prob=0.5), 0, np.arange(10), 2
        )
        assert not d.warned.all()
        np.testing.assert_array_equal(shared, 0.05)
    finally:
        unregister_delivery_model("CACHED")


# --------------------------------------------------------------------------- bit-identity
_REF_CASES = {
    "NC": dict(scheme="NC"),
    "NClog": dict(scheme="NC", reaction_time_model="lognormal"),
    "V2I": dict(scheme="V2I"),
    "V2Islotted": dict(scheme="V2I", queue_model="slotted"),
    "V2Islottedwarm": dict(scheme="V2I", queue_model="slotted", slot_warmup=200),
    "SV2I": dict(scheme="SV2I"),
    "SV2Ilog": dict(scheme="SV2I", reaction_time_model="lognormal"),
    "V2Inobs": dict(scheme="V2I", base_station_in_range=False),
}


@pytest.mark.parametrize("case", list(_REF_CASES))
@pytest.mark.parametrize("handover", [True, False])
@pytest.mark.parametrize("seed", [0, 7])
def test_builtins_bit_identical_to_pre_refactor(case, handover, seed):
    """tests/data/delivery_reference.npz was written by main before the refactor
    (tools/make_delivery_reference.py): every float must be identical."""
    ref = np.load(REFERENCE)
    c = CommParams(perfect_handover=handover, handover_miss_prob=0.3, **_REF_CASES[case])
    d = sample_delivery(c, seed, np.arange(200), 3)
    tag = f"{case}_ho{int(handover)}_s{seed}"
    np.testing.assert_array_equal(d.informed_s, ref[f"{tag}_informed"])
    np.testing.assert_array_equal(d.warned_s, ref[f"{tag}_warned"])


def test_v2i_load_inputs_bit_identical_to_pre_refactor():
    ref = np.load(REFERENCE)
    c = CommParams(scheme="V2I", perfect_handover=False, handover_miss_prob=0.3)
    runs = np.arange(200)
    d = sample_delivery(c, 3, runs, 3, in_system=(runs * 7) % 13)
    np.testing.assert_array_equal(d.informed_s, ref["V2Iinsys_informed"])
    np.testing.assert_array_equal(d.warned_s, ref["V2Iinsys_warned"])
    d = sample_delivery(c, 3, runs, 3, arrival_rate_hz=np.linspace(0, 95, 200))
    np.testing.assert_array_equal(d.informed_s, ref["V2Ilam_informed"])
    np.testing.assert_array_equal(d.warned_s, ref["V2Ilam_warned"])


# --------------------------------------------------------------------------- the registry
def test_builtins_first_in_registration_order():
    names = scheme_names()
    assert names[:3] == ("NC", "V2I", "SV2I")
    assert names.index("FIXED50") < names.index("JITTER")
    assert [delivery_model(n).colour for n in names[:3]] == ["tab:red", "tab:orange", "tab:green"]
    assert not delivery_model("nc").has_warning and delivery_model("sv2i").has_warning
    assert (
        delivery_model("V2I").meets_traffic_load and not delivery_model("SV2I").meets_traffic_load
    )


def test_duplicate_name_is_an_error_unless_replace():
    with pytest.raises(InputError, match="registered already"):
        register_delivery_model(Fixed("fixed50"))  # any letter case
    with pytest.raises(InputError, match="registered already"):
        register_delivery_model(Fixed("SV2I"))
    before = scheme_names()
    register_delivery_model(Fixed("FIXED50", "tab:olive", "replaced"), replace=True)
    try:
        assert scheme_names() == before
        assert delivery_model("fixed50").description == "replaced"
    finally:
        register_delivery_model(TEST_MODELS["FIXED50"], replace=True)


def test_unknown_name_names_comm_scheme_and_lists_choices():
    with pytest.raises(InputError) as exc:
        delivery_model("LTE")
    msg = str(exc.value)
    assert msg.startswith("comm.scheme = 'LTE' is not allowed: choose one of NC, V2I, SV2I")
    assert "FIXED50" in msg
    with pytest.raises(InputError, match="comm.scheme = 'LTE' is not allowed"):
        from v2xsafety.experiments import simulate_platoon
        from v2xsafety.scenario import load_scenario

        simulate_platoon(load_scenario(ROOT / "scenarios" / "case2.toml"), scheme="LTE")


def test_registry_errors():
    with pytest.raises(InputError, match="not a DeliveryModel"):
        register_delivery_model("FIXED60")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="name"):
        register_delivery_model(Fixed("has space"))
    with pytest.raises(InputError, match="built-in"):
        unregister_delivery_model("v2i")
    with pytest.raises(InputError, match="comm.scheme = 'NOPE'"):
        unregister_delivery_model("NOPE")


def test_comm_scheme_accepts_registered_names_in_any_case():
    """The scenario asks the registry (the [comm] section does not import it, issue 22):
    any letter case of a registered name, stored in the registered spelling."""
    from v2xsafety.scenario import Scenario

    assert Scenario(comm=CommParams(scheme="fixed50")).comm.scheme == "FIXED50"
    assert Scenario(comm=CommParams(scheme="neverw")).comm.scheme == "NeverW"
    with pytest.raises(InputError, match="comm.scheme = 'LTE' is not allowed: choose one of NC"):
        Scenario(comm=CommParams(scheme="LTE"))
    with pytest.raises(InputError, match="comm.scheme = 'LTE' is not allowed: choose one of NC"):
        scenario_from_dict({"comm": {"scheme": "LTE"}})


def test_simulate_platoon_with_a_registered_model():
    from v2xsafety.experiments import simulate_platoon
    from v2xsafety.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "case2.toml")
    res = simulate_platoon(sc, scheme="fixed50", n_runs=2, n_trace=0)
    assert res.scheme == "FIXED50"
    np.testing.assert_allclose(res.metrics["warning_delay_s"][:, 1], 0.05)


# --------------------------------------------------------------------------- the CLI
PLUGIN = """
import numpy as np

from v2xsafety.comm.models import DeliveryModel, register_delivery_model


class Fixed(DeliveryModel):
    def draw_warned(self, comm, seed, runs, n_followers, **load):
        return np.full((runs.shape[0], n_followers), 0.05)


register_delivery_model(Fixed("FIXED50", "tab:purple", "every follower warned after 50 ms"))
"""


@pytest.fixture
def plugin(tmp_path) -> str:
    p = tmp_path / "fixed50.py"
    p.write_text(PLUGIN)
    return str(p)


def _cli_json(*argv: str) -> dict:
    proc = run_cli(*argv, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_plugin_model_in_latency_and_run(plugin):
    lat = _cli_json("--plugin", plugin, "latency", "--scheme", "fixed50", "--json",
                    "--samples", "1000")  # fmt: skip
    assert lat["scheme"] == "FIXED50"
    assert lat["p50_s"] == lat["p99_s"] == lat["min_s"] == lat["max_s"] == 0.05
    run = _cli_json("--plugin", plugin, "run", "scenarios/case2.toml", "--scheme", "FIXED50",
                    "--json")  # fmt: skip
    assert run["scheme"] == "FIXED50"
    assert run["followers"][0]["warning_delay_s"] == pytest.approx(0.05)
    # without the plugin the name is unknown: one-line error listing the choices
    assert_input_error(
        run_cli("latency", "--scheme", "FIXED50", cwd=ROOT), "choose one of NC, V2I, SV2I"
    )


def test_plugin_model_in_help_bounds_sweep_tune(plugin, tmp_path):
    proc = run_cli("--plugin", plugin, "latency", "--help", cwd=ROOT)
    assert proc.returncode == 0 and "NC|V2I|SV2I|TRACE|FIXED50" in proc.stdout
    b = _cli_json("--plugin", plugin, "bounds", "scenarios/case2.toml", "--json")
    assert list(b["schemes"]) == ["NC", "V2I", "SV2I", "FIXED50"]
    f = b["schemes"]["FIXED50"]
    assert f["delay_s"] == 0.05 and f["delay_p99_s"] == 0.05 and f["r_steps"] == 5
    assert f["delay_statistic"].startswith("median of")
    assert b["schemes"]["SV2I"]["delay_statistic"] == "closed form"
    one = _cli_json("--plugin", plugin, "bounds", "scenarios/case2.toml", "--scheme", "fixed50",
                    "--json")  # fmt: skip
    assert list(one["schemes"]) == ["FIXED50"]
    sw = _cli_json("--plugin", plugin, "sweep", "scenarios/case2.toml", "--param",
                   "danger.lead_decel_mps2=6:7:2", "--scheme", "FIXED50", "--scheme", "nc",
                   "--runs", "1", "--json")  # fmt: skip
    assert "FIXED50" in json.dumps(sw) and "NC" in json.dumps(sw)
    tu = _cli_json("--plugin", plugin, "tune", "scenarios/case2.toml", "--scheme", "FIXED50",
                   "--max-slip", "0.1", "--grid", "2", "--json")  # fmt: skip
    assert tu["scheme"] == "FIXED50"


# --- a model owns its section and sees only it (issue 22, item 2) ----------------------
@dataclass(frozen=True)
class _FixedParams(Params):
    section: ClassVar[str] = "fixedsec"

    delay_s: float = param(0.05, "s", "the delay of every warning", ge=0.0, le=10.0)


class _FixedSec(DeliveryModel):
    def draw_warned(self, comm, seed, runs, n_followers, **load):
        return np.full((runs.size, n_followers), self.own.delay_s)


def test_a_delivery_model_owns_its_section():
    """As [acc] is the ACC law's: a TOML table of its own, defaults where not given, in
    the resolved scenario; the scenario binds it to the model (delivery_part)."""
    model = register_delivery_model(_FixedSec("FIXEDSEC", params=_FixedParams))
    try:
        sc = scenario_from_dict({"comm": {"scheme": "fixedsec"}, "fixedsec": {"delay_s": 0.2}})
        assert sc.comm.scheme == "FIXEDSEC" and sc.to_dict()["fixedsec"] == {"delay_s": 0.2}
        assert scenario_from_dict({}).section_params("fixedsec") == _FixedParams()
        bound = sc.delivery_part()
        assert bound.own is sc.section_params("fixedsec") and bound.name == "FIXEDSEC"
        runs = np.arange(3, dtype=np.int64)
        load = {"arrival_rate_hz": np.zeros(3), "in_system": None}
        np.testing.assert_array_equal(
            bound.draw_warned(sc.comm, np.uint64(0), runs, 2, **load), np.full((3, 2), 0.2)
        )
        # through the engine, bound the same way
        from v2xsafety.experiments import simulate_platoon

        res = simulate_platoon(sc, n_runs=3, n_trace=0, warn=False)
        np.testing.assert_array_equal(res.metrics["warning_delay_s"][:, 1], np.full(3, 0.2))
        # unbound, the model refuses to draw: the table's values are never ignored silently
        with pytest.raises(InputError, match=r"owns the section \[fixedsec\].*not bound"):
            model.draw_warned(sc.comm, np.uint64(0), runs, 2, **load)
        with pytest.raises(InputError, match="fixedsec.delay_s = -1.0 is out of range"):
            scenario_from_dict({"fixedsec": {"delay_s": -1.0}})
    finally:
        unregister_delivery_model("FIXEDSEC")
    with pytest.raises(InputError, match="unknown section 'fixedsec'"):
        scenario_from_dict({"fixedsec": {"delay_s": 0.2}})


def test_a_model_section_may_not_take_a_fixed_sections_name():
    @dataclass(frozen=True)
    class Clash(Params):
        section: ClassVar[str] = "comm"

    register_delivery_model(_FixedSec("CLASHSEC", params=Clash))
    try:
        with pytest.raises(InputError, match=r"section \[comm\] is taken"):
            scenario_from_dict({})
    finally:
        unregister_delivery_model("CLASHSEC")


def test_expected_delay_takes_the_comm_section_and_the_load_as_data():
    """V2I's closed form from [comm] and a CellLoad computed beforehand (no traffic
    import in the model): 1/(mu - lambda_k) averaged over the steps, or (E[N] + 1)/mu."""
    from v2xsafety.comm.models.base import CellLoad

    comm = CommParams()
    v2i, legs = delivery_model("V2I"), comm.tau_ul_s + comm.tau_dl_s
    assert v2i.expected_delay_s(comm) == pytest.approx(legs + 1.0 / (100.0 - 80.0))
    lam = np.array([50.0, 90.0])
    got = v2i.expected_delay_s(comm, CellLoad(arrival_rate_hz=lam))
    assert got == pytest.approx(legs + 0.5 * (1.0 / 50.0 + 1.0 / 10.0))
    got = v2i.expected_delay_s(comm, CellLoad(mean_in_system=np.array([1.0, 3.0])))
    assert got == pytest.approx(legs + 3.0 / 100.0)
    assert delivery_model("NC").expected_delay_s(comm) == comm.reaction_time_s


def test_an_expected_delay_of_the_old_interface_warns_and_gets_the_scenario():
    from v2xsafety.scenario.parts import expected_delay_s

    class Old(DeliveryModel):
        def draw_warned(self, comm, seed, runs, n_followers, **load):
            return np.full((runs.size, n_followers), 0.05)

        def expected_delay_s(self, scenario):
            return 2.0 * scenario.comm.tau_ul_s

    register_delivery_model(Old("OLDDELAY"))
    try:
        sc = scenario_from_dict({"comm": {"scheme": "OLDDELAY"}})
        with pytest.warns(DeprecationWarning, match=r"expected_delay_s\(scenario\)"):
            assert expected_delay_s(sc) == 2.0 * sc.comm.tau_ul_s
        assert expected_delay_s(sc, "SV2I") == pytest.approx(0.015 + 0.01)
    finally:
        unregister_delivery_model("OLDDELAY")

    class Odd(Old):  # one parameter, neither the scenario nor [comm]: not guessed
        def expected_delay_s(self, params):
            return 0.0

    with pytest.raises(InputError, match=r"'ODD': expected_delay_s takes \(comm, load=None\)"):
        expected_delay_s(sc, Odd("ODD"))


@dataclass(frozen=True)
class _PrivParams(Params):
    section: ClassVar[str] = "priv"

    delay_s: float = param(0.07, "s", "the delay of every warning", ge=0.0, le=10.0)


@dataclass(frozen=True)
class _PrivLaw(Params):
    section: ClassVar[str] = "privlaw"

    time_gap_s: float = param(1.4, "s", "the ACC time gap this private law holds", gt=0.0)


def _priv_parts():
    """An unregistered delivery model and an unregistered law, each with its own section
    (the law packs the built-in ACC row from its own time gap, so it runs the cached
    ACC kernel)."""
    import dataclasses

    from v2xsafety.control.laws import get_law
    from v2xsafety.control.laws.acc import AccParams

    acc = get_law("acc")

    def pack(params, ctx):
        return acc.pack(AccParams(time_gap_s=params.time_gap_s), ctx)

    law = dataclasses.replace(acc, name="privacc", params=_PrivLaw, pack=pack)
    return _FixedSec("PRIV", params=_PrivParams), law


def test_unregistered_parts_own_their_sections_through_simulate_platoon():
    """Issue 22 review, item 1: a model and a law handed in unregistered get the
    scenario's table of their section when it has one, else the bound section (the
    model), else their params class's defaults; a scenario file's table for their
    section loads when they are handed in.  Item 2: the result names the law that ran."""
    from v2xsafety.experiments import simulate_platoon
    from v2xsafety.experiments.paper import case_scenario
    from v2xsafety.scenario import dump_scenario, load_scenario

    model, law = _priv_parts()
    sc = case_scenario("case2")
    kw = {"n_runs": 2, "n_trace": 0, "warn": False}
    delay = lambda res: res.metrics["warning_delay_s"][:, 1]  # noqa: E731
    # no [priv] table: the defaults, then the bound section
    res = simulate_platoon(sc, scheme=model, law=law, **kw)
    np.testing.assert_array_equal(delay(res), np.full(2, 0.07))
    assert res.scheme == "PRIV" and res.law == res.law_name == "privacc"
    assert res.scenario.controller.law == "privacc"  # the result names the law that ran
    ref = simulate_platoon(sc.replace(acc=AccLike(1.4)), scheme=model, law="acc", **kw)
    for m in ("collision", "min_gap_m", "stop_time_s"):
        np.testing.assert_array_equal(res.metrics[m], ref.metrics[m], err_msg=m)
    bound = model.bind(_PrivParams(delay_s=0.2))
    np.testing.assert_array_equal(delay(simulate_platoon(sc, scheme=bound, **kw)), 0.2)
    assert sc.delivery_part(bound) is bound
    # a [priv] / [privlaw] table in the scenario wins (given in Python with replace)
    mine = sc.replace(priv=_PrivParams(delay_s=0.3), privlaw=_PrivLaw(time_gap_s=2.0))
    res = simulate_platoon(mine, scheme=bound, law=law, **kw)
    np.testing.assert_array_equal(delay(res), 0.3)
    same = model.bind(mine.section_params("priv"))
    ref = simulate_platoon(sc.replace(acc=AccLike(2.0)), scheme=same, law="acc", **kw)
    np.testing.assert_array_equal(res.metrics["min_gap_m"], ref.metrics["min_gap_m"])
    # the result's scenario written and read back, with the parts handed in
    text = dump_scenario(res.scenario)
    assert 'law = "privacc"' in text and "[privlaw]" in text and "handed in" in text
    with pytest.raises(InputError, match="unknown section"):  # not handed in
        scenario_from_dict(_toml(text))
    back = scenario_from_dict(_toml(text), parts=[law, model])
    assert back == res.scenario and back.law_part() is law
    again = simulate_platoon(back, scheme=model, **kw)
    np.testing.assert_array_equal(again.metrics["min_gap_m"], res.metrics["min_gap_m"])
    assert load_scenario(None, ["priv.delay_s=0.4"], parts=[model]).delivery_part(
        model
    ).own == _PrivParams(delay_s=0.4)
    with pytest.raises(InputError, match="unknown section 'priv'"):
        scenario_from_dict({"priv": {"delay_s": 0.2}})
    with pytest.raises(InputError, match="unknown section 'nosuch'"):
        sc.replace(nosuch=_PrivParams())


def AccLike(gap):  # noqa: N802 - reads as the section it builds
    from v2xsafety.control.laws.acc import AccParams

    return AccParams(time_gap_s=gap)


def _toml(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)
