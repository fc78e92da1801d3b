"""Simulation-based calibration of the calibration, plain synthetic likelihood (slow; tests/_sbc.py)."""
from __future__ import annotations

import pytest
from _sbc import check_simulation_based_calibration, small_model


@pytest.mark.slow
def test_simulation_based_calibration_plain():
    check_simulation_based_calibration(small_model(), None)
