"""Calibration reads its healthy logs chunk by chunk: the result does not depend on the cut.

A calibration needs exact quantiles (the CUSUM's ν, the leak sizer's bias, the envelope), least
squares (the operating-point model), window maxima and the diagnosis bank's threshold over every
healthy sample. Each is computed pass by pass over chunks; here every detector and method is
calibrated on the bench plant's healthy logs whole, cut into ragged chunks, and streamed from
their MCAP files with the residual recomputed on every pass, and the calibration files must be
equal (every number, bit for bit).
"""

from __future__ import annotations

import numpy as np
import pytest

from fdtde._util.errors import CalibrationError

from fdtde import api
from fdtde._util import normal_sums
from fdtde.detect import records as records_mod
from fdtde.calibration.bank import calibrate_bank
from fdtde.diagnosis.bank_healthy import bank_healthy_max
from fdtde.io.chunks import LogChunks
from fdtde.io.reader import open_log
from fdtde.io.mcap.writer import write_run

DETECTORS = ("threshold", "cusum", "leakage", "threshold-normalized", "cusum-normalized", "cusum-leak")


@pytest.fixture(scope="module")
def healthy_logs(tmp_path_factory):
    kw = dict(preset="bench", profile="pick-and-place", duration_s=24.0, day=1)  # day 0 (+9 K) limit-cycles
    runs = [api.simulate(seed=s, profile_seed=s, **kw) for s in (11, 12)]
    d = tmp_path_factory.mktemp("healthy")
    paths = []
    for i, r in enumerate(runs):
        paths.append(d / f"healthy-{i}.mcap")
        write_run(r, paths[-1])
    return runs, paths


def _content(cal):
    d = cal.to_dict()
    d.pop("created")
    d["inputs"] = [{k: v for k, v in i.items() if k not in ("path", "sha256")} for i in d["inputs"]]
    # a held-out group is named by its log's path (provenance, like the inputs'): the counts must agree
    d["validation"]["folds"] = [{k: v for k, v in f.items() if k != "group"} for f in d["validation"]["folds"]]
    return d


@pytest.fixture
def small_blocks(monkeypatch):
    # blocks of the normal equations and the kept residuals far shorter than a log: every
    # boundary is crossed, and every pass recomputes the residual from the file
    monkeypatch.setattr(normal_sums, "BLOCK_ROWS", 1000)
    monkeypatch.setattr(records_mod, "KEEP_SAMPLES", 0)
    monkeypatch.setattr(records_mod, "KEEP_VALUE_BYTES", 0)
    monkeypatch.setenv("FDTDE_SPILL_BYTES", "0")  # no temporary file either (test_spilled_passes_...)


@pytest.mark.parametrize(
    "detector,method",
    [
        ("threshold", "max-margin"),
        ("cusum", "quantile"),
        ("leakage", "max-margin"),
        ("threshold-normalized", "pot"),
        ("cusum-normalized", "max-margin"),
        ("cusum-leak", "max-margin"),
    ],
)
def test_chunked_calibration_equals_whole(healthy_logs, small_blocks, detector, method):
    runs, paths = healthy_logs
    kw = dict(detector=detector, method=method, window_s=0.1 if method == "pot" else None)
    whole = api.calibrate(runs, **kw)
    ragged = api.calibrate([LogChunks.of_run(r, samples=n) for r, n in zip(runs, (997, 4099))], **kw)
    streamed = api.calibrate([open_log(p, samples=3000) for p in paths], **kw)
    assert open_log(paths[0], samples=3000).streamed
    assert _content(ragged) == _content(whole)
    assert _content(streamed) == _content(whole)
    assert whole.inputs[0]["samples"] == len(runs[0])
    if detector == "threshold":
        assert whole.sizer and whole.bank  # the leak sizer and the bank were learned too


def test_a_refused_tail_is_refused_however_the_logs_are_cut(tmp_path, small_blocks):
    # 48 s of pick-and-place in 0.1 s windows, the loop's SOED at L = 1 (below the profile's jerk: its
    # velocity lags at the short moves) and no damping adaptation: the normalized CUSUM has a heavy tail here
    kw = dict(preset="bench", profile="pick-and-place", duration_s=24.0, day=1, estimator={"lipschitz": 1.0})
    runs = [api.simulate(seed=s, profile_seed=s, **kw) for s in (11, 12)]
    paths = [tmp_path / f"l1-{i}.mcap" for i in range(2)]
    for r, p in zip(runs, paths):
        write_run(r, p)
    kw = dict(detector="cusum-normalized", method="pot", window_s=0.1, estimator={"damping_tc": 0.0})
    messages = set()
    for logs in (
        runs,
        [LogChunks.of_run(r, samples=n) for r, n in zip(runs, (997, 4099))],
        [open_log(p, samples=3000) for p in paths],
    ):
        with pytest.raises(CalibrationError, match="heavy tail") as info:
            api.calibrate(logs, **kw)
        messages.add(info.value.message)
    assert len(messages) == 1


def test_residual_kept_between_passes_when_short(healthy_logs):
    runs, paths = healthy_logs
    from fdtde.detect.records import HealthyRecords
    from fdtde.calibration.healthy import HealthyLog
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.estimation.residual import compute_residual, model_of

    log = open_log(paths[0], samples=3000)
    rec = HealthyLog(log, model_of(log), ResidualEstimator.from_dict(log.metadata["estimator"]))
    h = HealthyRecords([rec])
    first = [r.delta_hat.copy() for r, _ in h.chunks()]
    again = [r.delta_hat for r, _ in h.chunks()]
    assert rec.passes == 1 and rec.samples == len(runs[0])
    whole = compute_residual(runs[0], estimator=ResidualEstimator.from_dict(log.metadata["estimator"]))
    np.testing.assert_array_equal(np.concatenate(first), whole.delta_hat)
    np.testing.assert_array_equal(np.concatenate(again), whole.delta_hat)


def test_bank_on_stretches_of_a_long_log(healthy_logs, monkeypatch):
    # a log longer than the diagnosis window is scanned in stretches of it, each with its own
    # healthy segment; the stretches do not depend on the chunks the log is read in
    runs, paths = healthy_logs
    from fdtde.diagnosis.settings import DiagnosisSettings
    from fdtde.model.presets import load_preset

    n = len(runs[0]) // 2 + 17
    settings = DiagnosisSettings(whole_samples=n)
    plant = load_preset("bench").plant
    got = calibrate_bank([open_log(p, samples=3000) for p in paths], plant, settle_s=2.0, settings=settings)
    want = []
    for r in runs:
        vals = []
        for sl in (slice(0, n), slice(n, None)):
            part = type(r)(
                time=r.time[sl],
                signals={k: v[sl] for k, v in r.signals.items()},
                metadata=r.metadata,
                start_ns=r.start_ns,
            )
            v = bank_healthy_max(part, plant, settle_s=2.0)
            if v is not None:
                vals.append(v)
        assert len(vals) == 2  # both halves are long enough for the bank
        want.append(max(vals))
    assert got.healthy_max == max(want) and got.n_runs == 2
    whole = calibrate_bank(runs, plant, settle_s=2.0)
    assert whole.healthy_max != got.healthy_max  # the whole log is not what was scanned
    stretches = list(LogChunks.of_run(runs[0], samples=777).stretches(n))
    assert [len(s) for s in stretches] == [n, len(runs[0]) - n]
    np.testing.assert_array_equal(np.concatenate([s.time for s in stretches]), runs[0].time)


def test_bank_stretches_on_forked_workers_are_those_of_one_process(healthy_logs, monkeypatch):
    # start_bank scores stretch k of all the logs' stretches on worker k mod W: every stretch once, with its
    # log, and the same threshold as calibrate_bank in this process
    from fdtde.calibration import bank
    from fdtde.diagnosis.settings import DiagnosisSettings
    from fdtde.model.presets import load_preset

    runs, paths = healthy_logs
    settings = DiagnosisSettings(whole_samples=len(runs[0]) // 2 + 17)  # two stretches a log, each long enough
    plant = load_preset("bench").plant
    logs = [open_log(p, samples=2000) for p in paths]
    one = bank._stretch_maxima(logs, plant, 2.0, 0, settings, 0, 1)
    assert [(k, j) for k, j, _ in one] == [(0, 0), (1, 0), (2, 1), (3, 1)]
    assert sum(bool(np.isfinite(v)) for *_, v in one) >= 3  # scores to tell the stretches apart
    for workers in (2, 3):
        shares = [bank._stretch_maxima(logs, plant, 2.0, 0, settings, i, workers) for i in range(workers)]
        assert sorted(x for s in shares for x in s) == sorted(one)
        assert [len(s) for s in shares] == [len(one[i::workers]) for i in range(workers)]
    want = bank.calibrate_bank(logs, plant, settle_s=2.0, settings=settings)
    assert want.healthy_max == max(v for *_, v in one) and want.n_runs == 2
    for fork in (True, False):
        assert bank.start_bank(logs, plant, settle_s=2.0, settings=settings, fork=fork)() == want
    # where nothing forks (here: already in a forked worker's task), each log is read once, not once a share
    from fdtde._util import forked

    reads: list[int] = []
    orig = LogChunks.stretches
    monkeypatch.setattr(LogChunks, "stretches", lambda self, n: reads.append(n) or orig(self, n))
    monkeypatch.setattr(forked, "_TASK", (None, ()))
    assert bank.start_bank(logs, plant, settle_s=2.0, settings=settings, fork=True)() == want
    assert len(reads) == len(logs)


def test_calibrate_streams_a_log_too_large_to_read_whole(healthy_logs, tmp_path):
    import json
    import subprocess
    import sys

    _, paths = healthy_logs
    out = tmp_path / "c.json"
    p = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys\nfrom fdtde.io.mcap import reader as mcap_reader\n"
            "mcap_reader.available_memory = lambda: 1000\nfrom fdtde.cli import main\n"
            f"sys.exit(main(['calibrate', r'{paths[0]}', r'{paths[1]}', '-o', r'{out}']))",
        ],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    assert json.loads(out.read_text())["mu"] == api.calibrate(paths).mu


@pytest.mark.parametrize("detector", ["leakage", "cusum-normalized"])
def test_values_kept_between_passes_equal_values_computed_again(healthy_logs, monkeypatch, detector):
    """The second pass of a quantile from the first pass's kept values, or from the log read again: the same."""
    _, paths = healthy_logs
    kept = api.calibrate([open_log(p, samples=3000) for p in paths], detector=detector)
    monkeypatch.setattr(records_mod, "KEEP_SAMPLES", 0)
    monkeypatch.setattr(records_mod, "KEEP_VALUE_BYTES", 0)
    again = api.calibrate([open_log(p, samples=3000) for p in paths], detector=detector)
    assert _content(kept) == _content(again)


def _healthy_log(path):
    from fdtde.calibration.healthy import HealthyLog
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.estimation.residual import model_of

    log = open_log(path, samples=500)
    return HealthyLog(log, model_of(log), ResidualEstimator.from_dict(log.metadata["estimator"]))


def _passes(rec):
    """One pass over ``rec``: every array of its chunks, concatenated."""
    chunks = list(rec)
    return [np.concatenate([getattr(r, k) for r in chunks]) for k in ("time", "psi", "delta_hat", "p_l", "u")] + [
        np.concatenate([r.cond[k] for r in chunks]) for k in ("at_rest", "breakaway")
    ]


@pytest.mark.parametrize("detector", ["threshold", "cusum-normalized", "cusum-leak"])
def test_spilled_passes_equal_passes_computed_again(healthy_logs, monkeypatch, detector):
    """A log too long to keep is written to a temporary file on its first pass and read back: the same calibration."""
    _, paths = healthy_logs
    monkeypatch.setattr(records_mod, "KEEP_SAMPLES", 0)
    monkeypatch.setattr(records_mod, "KEEP_VALUE_BYTES", 0)
    spilled = api.calibrate([open_log(p, samples=3000) for p in paths], detector=detector)
    monkeypatch.setenv("FDTDE_SPILL_BYTES", "0")
    again = api.calibrate([open_log(p, samples=3000) for p in paths], detector=detector)
    assert _content(spilled) == _content(again)


def test_a_spill_is_read_back_bit_for_bit_and_gives_up_past_its_budget(healthy_logs, monkeypatch):
    from fdtde._util import spill

    _, paths = healthy_logs
    monkeypatch.setattr(records_mod, "KEEP_SAMPLES", 0)
    rec = _healthy_log(paths[0])
    first = _passes(rec)
    assert rec.passes == 1 and rec._spill is not None and len(rec._spill) > 3
    for a, b in zip(first, _passes(rec)):  # read back from the file: every array, bit for bit
        np.testing.assert_array_equal(a, b)
        assert a.dtype == b.dtype
    assert rec.passes == 1
    # the samples come back from the spill too (the bank's stretches), as the file gives them
    back, log = list(rec.raw()), list(open_log(paths[0], samples=500))
    assert not rec.raw().streamed and len(back) == len(log)
    for a, b in zip(back, log):
        np.testing.assert_array_equal(a.time, b.time)
        assert a.signals.keys() == b.signals.keys() and a.metadata == b.metadata and a.start_ns == b.start_ns
        for k in a.signals:
            np.testing.assert_array_equal(a.signals[k], b.signals[k])
    # a budget smaller than the log: the spill gives up mid-pass, and each pass computes again
    monkeypatch.setattr(spill, "SPILL_BYTES", 50_000)
    small = _healthy_log(paths[0])
    assert all(np.array_equal(a, b) for a, b in zip(first, _passes(small)))
    assert small._spill is None
    _passes(small)
    assert small.passes == 2
    monkeypatch.setenv("FDTDE_SPILL_BYTES", "0")
    assert spill.spill_budget() == 0 and not spill.Spill().add({"x": np.zeros(3)})


def test_a_pass_left_early_leaves_no_spill(healthy_logs, monkeypatch):
    _, paths = healthy_logs
    monkeypatch.setattr(records_mod, "KEEP_SAMPLES", 0)
    rec = _healthy_log(paths[0])
    it = iter(rec)
    for _ in range(3):
        next(it)
    it.close()  # as HealthyRecords.first_chunks does
    assert rec._spill is None
    whole = _passes(rec)  # a whole pass: computed, and spilled
    assert rec.passes == 2 and rec._spill is not None
    assert all(np.array_equal(a, b) for a, b in zip(whole, _passes(rec)))
    assert rec.passes == 2
