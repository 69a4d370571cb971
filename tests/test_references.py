"""Reference profiles beyond the paper's sine: exact derivatives, limits, seeds, tracking, metadata."""

from __future__ import annotations

import numpy as np
import pytest

from fdtde._util.errors import InputError, UsageError
from fdtde.sim.references import (
    PROFILES,
    CsvReference,
    MultisineReference,
    SineReference,
    make_reference,
    pick_and_place,
    reference_from_dict,
    trapezoid,
)
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate

T = np.arange(0, 30, 0.005)


@pytest.mark.parametrize("profile", PROFILES)
def test_derivatives_are_exact(profile):
    ref = make_reference(profile, seed=4)
    d = ref.derivatives(T)
    h = 1e-5
    for k in range(3):  # each column against a central difference of the one before
        num = (ref.derivatives(T + h)[:, k] - ref.derivatives(T - h)[:, k]) / (2 * h)
        scale = np.max(np.abs(d[:, k + 1])) + 1e-12
        inner = (T > 0.01) & (T < 29.99)
        assert np.max(np.abs(num - d[:, k + 1])[inner]) < 2e-4 * scale + 1e-9, (profile, k)


@pytest.mark.parametrize("profile", ["multisine", "trapezoid", "pick-and-place"])
def test_profiles_stay_within_travel_and_speed_and_start_at_rest(profile):
    d = make_reference(profile, seed=7).derivatives(T)
    assert np.max(np.abs(d[:, 0])) <= 0.015 + 1e-9
    assert np.max(np.abs(d[:, 1])) <= 0.010 * (1 + 1e-6)
    assert abs(d[0, 1]) < 1e-12 and abs(d[0, 2]) < 1e-12


def test_point_to_point_moves_hold_still_between_moves():
    d = trapezoid().derivatives(T)
    still = np.abs(d[:, 1]) < 1e-12
    assert 0.15 < still.mean() < 0.5  # holds of 1.5 s between 4.4 s moves
    assert set(np.round(d[still, 0], 9)) <= {-0.01, 0.01}


def test_pick_and_place_is_seeded():
    a, b, c = pick_and_place(seed=1), pick_and_place(seed=1), pick_and_place(seed=2)
    assert a == b and a != c
    np.testing.assert_array_equal(a.derivatives(T), b.derivatives(T))


@pytest.mark.parametrize("profile", PROFILES)
def test_metadata_rebuilds_the_same_reference(profile):
    ref = make_reference(profile, seed=3)
    again = reference_from_dict(ref.to_dict())
    np.testing.assert_array_equal(again.derivatives(T), ref.derivatives(T))


def test_the_paper_sine_stays_the_default():
    assert make_scenario("healthy").reference == SineReference()
    assert make_scenario("healthy", profile="sine").reference.to_dict()["amplitude_m"] == 0.020


def test_the_ftc_tracks_every_profile_and_its_residual_stays_healthy(paper):
    scen = [make_scenario("healthy", profile=p, profile_seed=5) for p in PROFILES]
    for s in scen:
        b = simulate(paper, s, seeds=[9])
        e = b["x1"][0] - b["y_d"][0]
        assert np.sqrt(np.mean(e**2)) < 2e-5, (s.reference.to_dict()["type"], np.sqrt(np.mean(e**2)))
        assert np.max(np.abs(b["delta_hat"][0][b.time >= 1.0])) < 60


def test_replay_shadow_reproduces_a_pick_and_place_log(paper):
    from fdtde.replays import replay_run as replay

    run = simulate(paper, make_scenario("leak-abrupt", profile="pick-and-place", profile_seed=2), seeds=[1]).run(0)
    r = replay(run, ["ftc"], "shadow")
    assert r.controllers["ftc"]["rms_command_diff_v"] < 1e-9


def test_a_csv_reference_follows_the_file(tmp_path):
    ref = trapezoid()
    t = np.arange(0, 30, 0.01)
    p = tmp_path / "ref.csv"
    np.savetxt(p, np.column_stack([t, ref.derivatives(t)[:, 0]]), delimiter=",", header="t,y_d", comments="")
    csv = make_reference(f"csv:{p}")
    assert isinstance(csv, CsvReference)
    got, want = csv.derivatives(T), ref.derivatives(T)
    np.testing.assert_allclose(got[:, 0], want[:, 0], atol=1e-6)
    inner = (T > 0.5) & (T < 29.5)
    assert np.max(np.abs(got[inner, 1] - want[inner, 1])) < 0.05 * 0.010


@pytest.mark.parametrize(
    "text,words",
    [
        ("time,pos\n0,1\n", r"columns t \[s\] and y_d \[m\]"),
        ("t,y_d\n" + "".join(f"{k},{k}\n" for k in range(20)), "in metres"),
        ("t,y_d\n0,0\n", "at least 10"),
    ],
)
def test_a_bad_csv_reference_is_refused(tmp_path, text, words):
    p = tmp_path / "r.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=words):
        make_reference(f"csv:{p}")


def test_an_unknown_profile_is_refused():
    with pytest.raises(UsageError, match="known: sine, multisine"):
        make_reference("zigzag")
    with pytest.raises(UsageError):
        MultisineReference(frequencies=())
