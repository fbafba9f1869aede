"""ISO 2631-1 Wk weighting against the README's claims: the analog prototype gives 0.4825,
0.9672, 1.0544 and 0.7687 at 1, 4, 6.3 and 16 Hz (the table: 0.482, 0.967, 1.054, 0.768), and the
digital filters the reports use (bilinear at 500 Hz and 1 kHz) are within 0.2 % of the table."""

from __future__ import annotations

import numpy as np
import pytest

from bench.analysis.iso2631 import (
    ISO_TABLE_CHECK,
    wk_digital_response,
    wk_filter,
    wk_response,
    wk_rms,
)
from bench.contract.errors import ConfigError

FREQS = np.array(list(ISO_TABLE_CHECK))
TABLE = np.array(list(ISO_TABLE_CHECK.values()))


README_ANALOG = np.array([0.4825, 0.9672, 1.0544, 0.7687])
"""The README's four-digit figures of the analog filter at FREQS."""
DIGITAL_REL = 0.002
"""The README's claim for the digital filters, used as the bound (it was 1 %). Measured: largest
deviation from the table 0.17 % (500 Hz at 16 Hz, where the bilinear warping is largest), 0.10 %
at 1 kHz (the analog prototype itself is 0.10 % off the three-digit table at 1 Hz); margin to the
bound 0.03 %. Nearest wrong filters tried: f3 12.5 -> 12.625 Hz (1 %) moves the 16 Hz gain by
0.78 % (500 Hz) and 0.59 % (1 kHz), inside the old 1 % and outside 0.2 %; f6 or Q4 1 % off fail
too."""


def test_analog_wk_gives_the_readmes_figures() -> None:
    # Rounded to the README's four digits: the bound is the rounding, 5e-5.
    np.testing.assert_allclose(np.abs(wk_response(FREQS)), README_ANALOG, rtol=0, atol=5e-5)
    np.testing.assert_allclose(np.abs(wk_response(FREQS)), TABLE, rtol=0.001)  # 3 digits


@pytest.mark.parametrize("fs_hz", [500.0, 1000.0])
def test_digital_wk_matches_the_iso_table_within_0_2_percent(fs_hz: float) -> None:
    np.testing.assert_allclose(np.abs(wk_digital_response(FREQS, fs_hz)), TABLE, rtol=DIGITAL_REL)


def test_wk_is_a_band_pass() -> None:
    mag = np.abs(wk_response(np.array([0.01, 5.0, 1000.0])))
    assert mag[0] < 1e-3 and mag[1] > 0.9 and mag[2] < 0.02


@pytest.mark.parametrize("method", ["bilinear", "fft"])
@pytest.mark.parametrize("f_hz", [1.0, 4.0, 16.0])
def test_weighted_rms_of_a_sine_is_its_rms_times_the_table_value(method: str, f_hz: float) -> None:
    fs = 500.0
    t = np.arange(0.0, 40.0, 1.0 / fs)
    x = 2.0 * np.sin(2 * np.pi * f_hz * t)
    got = wk_rms(x, fs, keep=t >= 10.0, method=method)  # type: ignore[arg-type]
    # Measured: within 0.17 % (bilinear at 16 Hz) of the table value; the claim is 0.2 %.
    assert got == pytest.approx(np.sqrt(2.0) * ISO_TABLE_CHECK[f_hz], rel=DIGITAL_REL)


def test_bad_input_is_a_config_error() -> None:
    with pytest.raises(ConfigError):
        wk_filter(np.zeros(10), -1.0)
    with pytest.raises(ConfigError):
        wk_filter(np.zeros(10), 500.0, method="magic")  # type: ignore[arg-type]
