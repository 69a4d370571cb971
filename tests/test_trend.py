"""The trend page's forecast: exceeded limits are said, lines are fitted over monotone stretches only."""

from __future__ import annotations

import numpy as np

from fdtde.ops.trend import forecast

LIMIT = 2e-8


def _series(per_night: list[list[float]], sd: float = 5e-10):
    nights, logs, x, c = [], [], [], []
    for d, values in enumerate(per_night):
        for k, v in enumerate(values):
            nights.append(f"2026-12-{11 + d:02d}")
            logs.append(f"log{d}{k}.mcap")
            x.append(d + 0.1 * k)
            c.append(v)
    return nights, logs, np.array(x), np.array(c), np.full(len(c), sd)


def test_a_log_above_the_limit_is_reported_not_forecast():
    fc = forecast(*_series([[0.5e-8, 0.6e-8], [1.0e-8, 2.3e-8]]), LIMIT)
    assert fc.exceeded == ("log11.mcap", "2026-12-12") and fc.reach_day is None
    assert fc.text.startswith("Limit exceeded in log11.mcap on 2026-12-12")
    assert "reaches" not in fc.text


def test_a_steady_rise_is_forecast_on_every_log_of_the_stretch():
    fc = forecast(*_series([[0.2e-8, 0.25e-8], [0.5e-8, 0.55e-8], [0.8e-8, 0.85e-8], [1.1e-8, 1.15e-8]]), LIMIT)
    assert fc.points == 8 and fc.nights == 4 and fc.first_night == "2026-12-11"
    assert 5.7 < fc.reach_day < 6.3  # 0.3e-8 a day from 0.2e-8 at day 0: day 6
    assert "8 log(s) over 4 night(s)" in fc.text


def test_only_the_trailing_monotone_stretch_is_fitted():
    # a repaired seal: high, then low, then rising again
    fc = forecast(*_series([[1.5e-8], [1.6e-8], [0.2e-8], [0.5e-8], [0.8e-8]]), LIMIT)
    assert fc.first_night == "2026-12-13" and fc.nights == 3 and fc.points == 3
    assert fc.reach_day is not None and fc.reach_day > 4.0


def test_no_line_through_an_abrupt_step():
    # flat, a step up (a new leak), flat: the stretch after the step has no rise to forecast
    flat_step = [[0.1e-8, 0.1e-8], [0.1e-8, 0.1e-8], [1.2e-8, 1.2e-8], [1.2e-8, 1.2e-8]]
    fc = forecast(*_series(flat_step), LIMIT)
    assert fc.first_night == "2026-12-13" and fc.points == 4
    assert fc.reach_day is None and "No rising trend" in fc.text
    naive_k = np.polyfit(*_series(flat_step)[2:4], 1)[0]
    assert naive_k > 0  # what a line through the step would claim


def test_too_few_points_say_so():
    fc = forecast(*_series([[0.3e-8], [0.2e-8], [0.4e-8]]), LIMIT)
    assert fc.reach_day is None and "at least 3 logs over 2 nights" in fc.text and fc.points == 2


def test_one_nights_logs_are_plotted_on_their_own_time_not_as_days():
    """Five logs processed within 4 s are seconds apart, not 0.0-0.4 'days'; logs without a start time
    are plotted in their order, and said so."""
    from fdtde.ops.history import HistoryRow
    from fdtde.ops.pages import one_night_axis

    def rows(starts):
        return [HistoryRow(f"s{k}", "p", "2026-12-14", "t", "ok", t_start_s=t) for k, t in enumerate(starts)]

    x, label = one_night_axis(rows([1.7e9 + k for k in range(5)]))
    assert label.startswith("seconds since") and list(x) == [0.0, 1.0, 2.0, 3.0, 4.0]
    x, label = one_night_axis(rows([1.7e9 + 600.0 * k for k in range(5)]))
    assert label.startswith("minutes since") and x[-1] == 40.0
    x, label = one_night_axis(rows([None] * 3))
    assert "order processed" in label and list(x) == [0.0, 1.0, 2.0]
