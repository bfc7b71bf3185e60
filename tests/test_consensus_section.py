"""Issue 22, items 2 and 3: ``[controller]`` keeps the law selector and the engine's
settings, the consensus law owns its gains in ``[consensus]``; the old keys stay as
deprecated aliases giving the same scenario (and so bit-identical results), and a law's
linearisation receives its own section and the engine's data, not the scenario."""

from __future__ import annotations

import warnings
from dataclasses import fields

import numpy as np
import pytest
from numba import njit

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.context import EngineContext
from v2xsafety.control.laws import get_law, register_law, unregister_law
from v2xsafety.control.laws.base import N_OBS, O_GAP, O_U, O_V
from v2xsafety.control.params import (
    DEPRECATED_KEYS,
    GAIN_KEYS,
    ConsensusParams,
    ControllerParams,
    DeprecatedKeyWarning,
)
from v2xsafety.errors import InputError
from v2xsafety.scenario import Scenario, dump_scenario, load_scenario, scenario_from_dict

#: the paper's gains, neither the defaults' nor each other's values
GAINS = {"cp": 0.12, "cv": 0.25, "cp0": 0.07, "cv0": 0.06, "delta_cp": 0.05,
         "delta_cv": 0.09, "gain_unit": "si"}  # fmt: skip


def _quiet(fn, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecatedKeyWarning)
        return fn(*args, **kw)


def test_controller_keeps_only_the_engine_settings_and_the_selector():
    """The gains are fields of [consensus] and of nothing in [controller]; the resolved
    scenario writes them under [consensus], which ``scenario --describe`` lists."""
    ctrl = {f.name for f in fields(ControllerParams) if f.metadata}
    assert not ctrl & set(GAIN_KEYS)
    assert ctrl == {"law", "topology", "sample_time_s", "noise_variance_m2ps4",
                    "standstill_spacing_m", "time_headway_s", "max_accel_mps2",
                    "brake_only_after_warning", "allow_unstable"}  # fmt: skip
    assert {f.name for f in fields(ConsensusParams) if f.metadata} == set(GAIN_KEYS)
    assert get_law("consensus").params is ConsensusParams
    sc = load_scenario("scenarios/case1.toml")
    d = sc.to_dict()
    assert set(d["consensus"]) == set(GAIN_KEYS) and not set(d["controller"]) & set(GAIN_KEYS)
    assert "\n[consensus]\ncp = 0.1\n" in dump_scenario(sc)
    assert load_scenario(None, []).section_params("consensus") == ConsensusParams()
    r = run_cli("scenario", "--describe")
    assert r.returncode == 0, r.stderr
    assert "consensus.delta_cp" in r.stdout and "controller.delta_cp" not in r.stdout


def test_old_keys_in_a_file_give_the_same_scenario(tmp_path):
    """``[controller] cp = ...`` (the file format before issue 22) loads to the scenario
    ``[consensus] cp = ...`` gives, with a DeprecatedKeyWarning naming the new key."""

    def body(sec: str) -> str:
        return (
            f"[{sec}]\n"
            + "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in GAINS.items())
            + ("" if sec == "controller" else "[controller]\n")
            + "sample_time_s = 0.02\n"
        )

    old, new = tmp_path / "old.toml", tmp_path / "new.toml"
    old.write_text(body("controller"))
    new.write_text(body("consensus"))
    with pytest.warns(DeprecatedKeyWarning, match=r"controller\.delta_cp is deprecated: use "
                      r"consensus\.delta_cp"):  # fmt: skip
        a = load_scenario(old)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecatedKeyWarning)  # the new spelling: no note
        b = load_scenario(new)
    assert a == b and dump_scenario(a) == dump_scenario(b)
    assert a.section_params("consensus") == ConsensusParams(**GAINS)
    assert a.controller.sample_time_s == 0.02


def test_old_and_new_key_disagreeing_is_an_error(tmp_path):
    both = tmp_path / "both.toml"
    both.write_text("[controller]\ncp = 0.3\n[consensus]\ncp = 0.2\n")
    with pytest.raises(InputError, match=r"controller\.cp = 0\.3 and consensus\.cp = 0\.2 "
                       "disagree"):  # fmt: skip
        load_scenario(both)
    same = tmp_path / "same.toml"
    same.write_text("[controller]\ncp = 0.2\n[consensus]\ncp = 0.2\n")
    assert _quiet(load_scenario, same).section_params("consensus").cp == 0.2
    with pytest.raises(InputError, match=r"override controller\.cp=0\.3 and consensus\.cp=0\.2"):
        load_scenario(None, ["controller.cp=0.3", "consensus.cp=0.2"])
    # an override changes the file's value under either name (overrides come after it)
    assert (
        _quiet(load_scenario, both.with_name("same.toml"), ["consensus.cp=0.4"])
        .section_params("consensus")
        .cp
        == 0.4
    )
    assert (
        _quiet(load_scenario, "scenarios/case1.toml", ["controller.cp=0.4"])
        .section_params("consensus")
        .cp
        == 0.4
    )
    r = run_main("scenario", "scenarios/case1.toml", "--set", "controller.cp=0.3", "--set",
                "consensus.cp=0.2")  # fmt: skip
    assert_input_error(r, "controller.cp=0.3", "consensus.cp=0.2", "disagree")
    r = run_main("scenario", str(both))
    assert_input_error(r, "controller.cp = 0.3", "consensus.cp = 0.2", "deprecated alias")


def test_old_override_gives_the_same_scenario_and_one_note_on_stderr():
    sets = [f"{k}={v!r}".replace("'", "") for k, v in GAINS.items()]
    with pytest.warns(DeprecatedKeyWarning):
        a = load_scenario("scenarios/case2.toml", [f"controller.{s}" for s in sets])
    b = load_scenario("scenarios/case2.toml", [f"consensus.{s}" for s in sets])
    assert a == b
    r = run_cli("scenario", "scenarios/case1.toml", "--set", "controller.delta_cp=0.07")
    assert r.returncode == 0, r.stderr
    assert r.stderr.splitlines() == [
        "warning: controller.delta_cp is deprecated: use consensus.delta_cp (the consensus "
        "law's gains moved from [controller] to its own section [consensus], issue 22)"
    ]
    assert "\n[consensus]\ncp = 0.1\ncv = 0.23\ncp0 = 0.08\ncv0 = 0.05\ndelta_cp = 0.07\n" in (
        r.stdout
    )


def test_python_aliases_of_the_old_section():
    """``ControllerParams(cp=...)``, ``controller.replace(cp=...)`` and reading
    ``scenario.controller.cp`` keep working, each with a DeprecatedKeyWarning."""
    with pytest.warns(DeprecatedKeyWarning, match="controller.cp is deprecated"):
        ctrl = ControllerParams(cp=0.3, gain_unit="si", law="acc")
    assert ctrl.law == "acc" and dict(ctrl.legacy_gains) == {"cp": 0.3, "gain_unit": "si"}
    assert "legacy_gains" not in ctrl.to_dict()
    sc = Scenario(controller=ctrl)
    assert sc.section_params("consensus") == ConsensusParams(cp=0.3, gain_unit="si")
    assert sc.controller.legacy_gains == () and sc.controller == ControllerParams(law="acc")
    with pytest.warns(DeprecatedKeyWarning, match="use consensus.cp"):
        assert sc.controller.cp == 0.3
    base = load_scenario("scenarios/case1.toml")
    with pytest.warns(DeprecatedKeyWarning):
        moved = base.replace(controller=base.controller.replace(delta_cp=0.07))
    assert moved.section_params("consensus").delta_cp == 0.07
    assert base.section_params("consensus").delta_cp == 0.04  # the original is untouched
    with pytest.warns(DeprecatedKeyWarning):
        assert (base.controller.delta_cp, moved.controller.delta_cp) == (0.04, 0.07)
        assert (
            base.controller.si_gains()
            == ConsensusParams(
                **{k: getattr(base.section_params("consensus"), k) for k in GAIN_KEYS}
            ).si_gains()
        )
    with pytest.raises(InputError, match=r"consensus\.cp = 0\.2 disagree"):
        Scenario(controller=_quiet(ControllerParams, cp=0.3),
                 parts=(("consensus", ConsensusParams(cp=0.2)),))  # fmt: skip
    with pytest.raises(InputError, match=r"delta_cv = -1\.0 is out of range"):
        _quiet(ControllerParams, delta_cv=-1.0)
    assert set(DEPRECATED_KEYS) == {f"controller.{k}" for k in GAIN_KEYS}


def test_sweep_axis_alias_resolves_to_the_new_key():
    """A sweep axis ``controller.delta_cp`` overrides ``consensus.delta_cp`` (its column
    keeps the key as typed); the same key twice under both names is refused."""
    from v2xsafety.experiments.sweep import parse_axis, run_sweep

    with pytest.warns(DeprecatedKeyWarning, match="use consensus.delta_cp"):
        ax = parse_axis("controller.delta_cp=0:0.1:3")
    assert ax.key == "controller.delta_cp"
    base = load_scenario("scenarios/case1.toml").to_dict()
    assert ax.overrides(2, base) == ["consensus.delta_cp=0.1"]
    with pytest.raises(InputError, match="two sweep axes name the same key"):
        run_sweep(load_scenario(None), [ax, parse_axis("consensus.delta_cp=0:0.1:3")], n_runs=1)


def test_old_keys_give_bit_identical_results():
    """The engine packs the same row from either spelling: the runs are equal bit for bit."""
    from v2xsafety.experiments import case_scenario, simulate_platoon

    old = _quiet(case_scenario, "case2", ["controller.delta_cp=0.06", "controller.cv=0.2"])
    new = case_scenario("case2", ["consensus.delta_cp=0.06", "consensus.cv=0.2"])
    a = simulate_platoon(old, scheme="SV2I", n_runs=3, n_trace=0, warn=False)
    b = simulate_platoon(new, scheme="SV2I", n_runs=3, n_trace=0, warn=False)
    for k in a.metrics:
        np.testing.assert_array_equal(a.metrics[k], b.metrics[k], err_msg=k)


# ------------------------------------------------------------------ item 2: linearisation
@njit
def _pd(i, obs, W, theta_i, row):
    return row[0] * (obs[i, O_GAP] - 20.0 - row[2] * obs[i, O_V]) + row[1] * (
        obs[i - 1, O_V] - obs[i, O_V]
    )


SEEN: dict[str, object] = {}


def _pd_new(params, ctx, controller, W, theta):
    SEEN.update(params=params, ctx=ctx, controller=controller)
    kp, kd, h = _pd_row(params)
    n = ctx.n_vehicles
    J = np.zeros((n, n, N_OBS))
    for i in range(1, n):
        J[i, i, O_GAP] = kp
        J[i, i, O_V] = -kp * h - kd
        J[i, i - 1, O_V] = kd
    return J, h


def _pd_old(scenario, n, W, theta):
    return _pd_new(scenario.section_params("pdlaw"), EngineContext(n_vehicles=n), None, W, theta)


def _pd_row(p):
    return [0.3, 0.9, 1.0] if p is None else [p.kp, p.kd, p.h]


def test_linearization_gets_its_section_and_the_engine_data_not_the_scenario():
    """A plugin's ``linearization(params, ctx, controller, W, theta)`` receives its own
    section, the engine context (N of the analysed string, T_s) and [controller]; the
    old ``f(scenario, n, W, theta)`` still runs, with a DeprecationWarning at
    registration, and gives the same analysis."""
    from dataclasses import dataclass
    from typing import ClassVar

    from v2xsafety.control.string_stability import stability_report
    from v2xsafety.params import Params, param

    @dataclass(frozen=True)
    class PdParams(Params):
        section: ClassVar[str] = "pdlaw"
        kp: float = param(0.3, "1/s^2", "gap gain", gt=0.0)
        kd: float = param(0.9, "1/s", "speed gain", gt=0.0)
        h: float = param(1.0, "s", "time gap", gt=0.0)

    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # the new interface: no warning
        register_law("pdlaw", _pd, params=PdParams, pack=lambda p, ctx: _pd_row(p),
                     linearization=_pd_new, replace=True)  # fmt: skip
    try:
        sc = load_scenario(None, ["controller.law=pdlaw", "pdlaw.kp=0.4",
                                  "controller.sample_time_s=0.02"])  # fmt: skip
        new = stability_report(sc, 6)
        assert SEEN["params"] == PdParams(kp=0.4)
        assert SEEN["ctx"].n_vehicles == 6 and SEEN["ctx"].sample_time_s == 0.02
        assert SEEN["controller"] is sc.controller
        with pytest.warns(DeprecationWarning, match=r"linearization\(scenario, n_vehicles"):
            register_law("pdlaw", _pd, params=PdParams, pack=lambda p, ctx: _pd_row(p),
                         linearization=_pd_old, replace=True)  # fmt: skip
        old = stability_report(sc, 6)
        assert new["base"]["string"]["max_ratio"] == old["base"]["string"]["max_ratio"]
        assert new["time_gap_s"] == old["time_gap_s"] == 1.0
    finally:
        unregister_law("pdlaw")


def test_builtin_closed_forms_take_the_parts_data():
    """The built-ins' closed forms read only what they are handed: the consensus one
    with [consensus] and the engine's time gap, cacc with ctx.sample_time_s."""
    from v2xsafety.control import linear as L
    from v2xsafety.control.consensus import adjacency

    sc = load_scenario(None, ["controller.time_headway_s=0.3", "consensus.cp=0.2"])
    W = adjacency(4, "predecessor")
    ctx = EngineContext(n_vehicles=4, sample_time_s=0.02)
    J, h = L.BUILTIN["consensus"](sc.section_params("consensus"), ctx, sc.controller, W, 0.0)
    assert h == 0.3 and J.shape == (4, 4, N_OBS)
    lin = L.law_linearization(sc, 4, W, 0.0, 20.0)
    np.testing.assert_array_equal(lin.jacobian, J)
    cacc = load_scenario(None, ["controller.law=cacc"]).section_params("cacc")
    Jc, _ = L.BUILTIN["cacc"](cacc, ctx, None, W, 0.0)
    assert Jc[1, 1, O_U] == pytest.approx(1.0 - 0.02 / cacc.time_gap_s)  # T_s from ctx


def test_the_legacy_storage_is_not_a_key():
    """``legacy_gains`` holds gains given as ``ControllerParams(cp=...)``: no file or
    override sets it, and nothing writes it."""
    with pytest.raises(InputError, match=r"unknown key 'controller\.legacy_gains'"):
        scenario_from_dict({"controller": {"legacy_gains": []}})
    with pytest.raises(InputError, match=r"unknown key 'controller\.legacy_gains'"):
        load_scenario(None, ["controller.legacy_gains=[]"])
    assert "legacy_gains" not in dump_scenario(load_scenario(None))


def test_a_user_law_cannot_take_a_registered_laws_section():
    """[consensus] (and [acc], ...) belong to their law: a plugin naming its params after
    one is refused instead of silently replacing the section."""
    for cls in (ConsensusParams, get_law("acc").params):
        with pytest.raises(InputError, match="needs a section name of its own"):
            register_law("thief", _pd, params=cls, pack=lambda p, ctx: [0.0, 0.0, 1.0])


def test_require_stable_keeps_its_old_call():
    from v2xsafety.control.consensus import require_stable

    sc = load_scenario(None, ["consensus.cp=100", "consensus.cp0=100", "consensus.cv=0",
                              "consensus.cv0=0"])  # fmt: skip
    with pytest.raises(InputError, match="consensus.cp, cv, cp0"):
        require_stable(sc.section_params("consensus"), sc.controller, 2)
    with pytest.warns(DeprecationWarning, match="require_stable"):
        with pytest.raises(InputError, match="unstable closed loop"):
            require_stable(sc.controller, 2)
    require_stable(ConsensusParams(), sc.controller, 2)  # the paper's gains: stable
