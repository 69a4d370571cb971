"""fdtde's Savitzky–Golay filter agrees with SciPy's (mode "interp") to rounding."""

import numpy as np
import pytest
from scipy.signal import savgol_filter as scipy_savgol

from fdtde._util.savgol import savgol_filter


@pytest.mark.parametrize(
    "window,order,deriv",
    [
        (7, 3, 0),
        (7, 3, 1),
        (7, 3, 2),
        (51, 3, 1),
        (51, 3, 2),
        (51, 2, 0),
        (51, 2, 1),
        (51, 1, 0),
        (11, 2, 1),
        (21, 4, 3),
        (21, 4, 1),
    ],
)
def test_equals_scipy(window, order, deriv):
    rng = np.random.default_rng(window * 10 + order + deriv)
    t = np.arange(5000) * 1e-3
    x = 0.02 * np.sin(2 * np.pi * t) + rng.normal(0, 1e-5, t.size) + 8e6 * (order == 1)
    got = savgol_filter(x, window, order, deriv=deriv, delta=1e-3)
    want = scipy_savgol(x, window, order, deriv=deriv, delta=1e-3)
    scale = np.max(np.abs(want))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale)
    # the ends (polynomial fits) and the interior (the convolution) both
    np.testing.assert_allclose(got[:window], want[:window], rtol=0, atol=1e-9 * scale)


def test_refuses_a_window_it_cannot_fit():
    with pytest.raises(ValueError):
        savgol_filter(np.zeros(5), 7, 3)
    with pytest.raises(ValueError):
        savgol_filter(np.zeros(50), 8, 3)
