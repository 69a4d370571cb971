"""The public Python API: complete, the same numbers as the command line, typed results."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import fdtde
from fdtde.calibration.result import CalibrationSettings


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "fdtde.cli", *map(str, args)], capture_output=True, text=True)


def test_every_exported_name_resolves():
    for name in fdtde.__all__:
        assert getattr(fdtde, name) is not None, name
    assert "calibrate" in dir(fdtde)


def test_detect_json_is_exactly_the_detection_to_dict(log_dir, tmp_path):
    cal_path = tmp_path / "cal.json"
    assert (
        _cli("calibrate", log_dir / "h1.mcap", log_dir / "h2.mcap", "--detector", "leakage", "-o", cal_path).returncode
        == 0
    )
    proc = _cli("detect", log_dir / "leak5.mcap", "--calibration", cal_path, "--json")
    assert proc.returncode == 0, proc.stderr
    api = fdtde.evaluate(log_dir / "leak5.mcap", cal_path).to_dict()
    assert json.loads(proc.stdout) == json.loads(json.dumps(api))
    assert api["alarm"] and api["detection_delay_s"] < 0.5 and abs(api["ct_hat"] - 5e-8) < 1e-8


def test_calibration_through_the_api_equals_the_command_line(log_dir, tmp_path):
    cal_path = tmp_path / "cal.json"
    assert (
        _cli("calibrate", log_dir / "h1.mcap", log_dir / "h2.mcap", "--method", "quantile", "-o", cal_path).returncode
        == 0
    )
    cli = fdtde.load_calibration(cal_path)
    api = fdtde.calibrate([log_dir / "h1.mcap", log_dir / "h2.mcap"], method="quantile")
    assert cli.mu == api.mu and cli.settings == api.settings
    assert [i["sha256"] for i in cli.inputs] == [i["sha256"] for i in api.inputs]


@pytest.mark.parametrize("method,margin,window", [("max-margin", 1.2, 1.0), ("quantile", 1.0, 1.0), ("pot", 1.0, 5.0)])
def test_calibration_defaults_live_in_one_place(method, margin, window):
    s = CalibrationSettings(method=method)
    assert (s.margin, s.window_s) == (margin, window)
    assert CalibrationSettings(method=method, margin=1.5, window_s=2.0).margin == 1.5


def test_runs_and_paths_calibrate_alike(log_dir):
    runs = [fdtde.load_log(log_dir / "h1.mcap"), fdtde.load_log(log_dir / "h2.mcap")]
    by_run = fdtde.calibrate(runs)
    by_path = fdtde.calibrate([log_dir / "h1.mcap", log_dir / "h2.mcap"])
    assert by_run.mu == by_path.mu and by_run.inputs[0]["sha256"] == by_path.inputs[0]["sha256"]


def test_simulate_matches_the_command_line_log(tmp_path):
    out = tmp_path / "s.mcap"
    assert _cli("simulate", "--scenario", "leak-abrupt", "--seed", "5", "--duration", "8", "-o", out).returncode == 0
    cli = fdtde.load_log(out)
    api = fdtde.simulate(scenario="leak-abrupt", seed=5, duration_s=8)
    for k in ("y", "p1", "p2", "u", "delta_hat"):
        np.testing.assert_array_equal(cli[k], api[k])
    assert api.fault["ct0"] == 2.5e-8 and api.healthy is False


def test_simulate_names_exactly_the_run_specs_fields():
    """``fdtde.simulate``'s keywords are :class:`RunSpec`'s fields with the same defaults (one list, checked)."""
    import dataclasses
    import inspect

    from fdtde.sim.one_run import RunSpec

    params = inspect.signature(fdtde.simulate).parameters
    fields = {f.name: f.default for f in dataclasses.fields(RunSpec)}
    assert {k: p.default for k, p in params.items()} == fields
    with pytest.raises(fdtde.UsageError, match="simulate has no parameter 'seeds'"):
        fdtde.simulate_to("x.mcap", seeds=3)


def test_typed_results_convert(log_dir):
    res = fdtde.residual(log_dir / "h1.mcap")
    assert list(res.to_dataframe().columns) == ["t", "psi1", "psi2", "psi3", "delta_hat"]
    rep = fdtde.replay(log_dir / "h1.mcap", ["ftc"], mode="shadow")
    assert rep.to_dict()["controllers"]["ftc"]["rms_command_diff_v"] < 1e-9
    assert list(rep.to_dataframe().columns) == ["t", "ftc_u"]
    ident = fdtde.identify(log_dir / "h1.mcap")
    assert set(ident.to_dict()["estimates"]) == {"g_a", "g_b", "h_a", "h_b", "h_c"}
    assert isinstance(ident.to_dataframe(), pd.DataFrame) and "acc_fit" in ident.to_dataframe()
    cmp = fdtde.compare(1, ["ftc"], n_seeds=2)
    assert len(cmp.to_dataframe()) == 2 and cmp.to_dict()["controllers"]["ftc"]["rms_error_mm"] < 0.02


def test_help_lists_every_exit_code():
    text = _cli("--help").stdout
    for code in fdtde.ExitCode:
        assert f"{int(code)} {code.meaning}" in text
    sub = _cli("nightly", "--help").stdout
    assert "9 nightly: another run holds the lock" in sub.replace("\n", " ").replace("  ", " ")


def test_an_open_log_is_named_by_its_file(log_dir):
    cal = fdtde.calibrate([log_dir / "h1.mcap", log_dir / "h2.mcap"], detector="leakage")
    det = fdtde.evaluate(fdtde.open_log(log_dir / "leak5.mcap"), cal)
    assert det.to_dict()["input"] == str(log_dir / "leak5.mcap")


def test_estimator_settings_change_only_what_they_name():
    """A log of a bench with a one-sample command delay: --psi3-tc (a dict here) keeps the delay.

    Ground truth: the same replay with the full estimator written out.
    """
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.model.presets import load_preset

    log = fdtde.simulate(preset="bench-variant", duration_s=22.0, seed=3, profile="multisine")
    own = ResidualEstimator.from_dict(log.metadata["estimator"])
    assert own.command_delay == 1
    changed = fdtde.residual(log, estimator={"psi3_tc": 0.3, "lipschitz": 3.0})
    d = own.to_dict()
    d.update(load_preset("bench-variant").detection)  # the preset's [detection], then the caller's
    d["psi3_tc"], d["differentiator"]["lipschitz"] = 0.3, 3.0  # written out by hand
    want = ResidualEstimator.from_dict(d)
    assert changed.estimator.to_dict() == want.to_dict() and changed.estimator.command_delay == 1
    np.testing.assert_array_equal(changed.delta_hat, fdtde.residual(log, estimator=want).delta_hat)
    cal = fdtde.calibrate([log], estimator={"psi3_tc": 0.3}, validate=False, min_model_fit=None)
    assert cal.estimator.command_delay == 1 and cal.estimator.psi3_tc == 0.3
    run = fdtde.simulate(preset="bench-variant", duration_s=1.0, estimator={"psi3_tc": 0.3})
    assert run.metadata["estimator"]["command_delay"] == 1 and run.metadata["estimator"]["psi3_tc"] == 0.3


def test_a_presets_detection_table_sets_the_replay_not_the_loop(tmp_path):
    """A preset whose loop fuses ψ3 at 0.5 s (its [estimator]) and whose [detection] says 0.15 s: the residuals
    calibrate and detect replay at 0.15 s, bit for bit the replay with that estimator written out; a setting
    given by the caller goes on top; an unknown key is refused with one line."""
    import dataclasses

    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.model.presets import load_preset, preset_from_dict

    variant = load_preset("bench-variant")
    slow = dataclasses.replace(
        variant, estimator={**variant.estimator, "psi3_tc": 0.5}, detection={"psi3_tc": 0.15}
    )
    log = fdtde.simulate(preset=slow, duration_s=22.0, seed=4, profile="multisine")
    assert log.metadata["estimator"]["psi3_tc"] == 0.5
    d = ResidualEstimator.from_dict(log.metadata["estimator"]).to_dict()
    d["psi3_tc"] = 0.15
    want = ResidualEstimator.from_dict(d)
    got = fdtde.residual(log)
    assert got.estimator.to_dict() == want.to_dict() and got.estimator.command_delay == 1
    np.testing.assert_array_equal(got.delta_hat, fdtde.residual(log, estimator=want).delta_hat)
    assert fdtde.calibrate([log], validate=False, min_model_fit=None).estimator.psi3_tc == 0.15
    assert fdtde.residual(log, estimator={"psi3_tc": 0.3}).estimator.psi3_tc == 0.3
    with pytest.raises(fdtde.InputError, match=r"unknown \[detection\] key\(s\) psi4"):
        preset_from_dict({"plant": {}, "detection": {"psi4": 1}}, source="p.toml")
