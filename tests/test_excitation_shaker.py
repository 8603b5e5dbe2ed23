"""Tests of studio.excitation.shaker: the shaker limits and whether a record fits them."""

from __future__ import annotations

import pytest

from studio.errors import StudioInputError
from studio.excitation import G_ACC, ShakerCheck, ShakerLimits, check_shaker


# ---------------------------------------------------------------------------------------------
# shaker check
# ---------------------------------------------------------------------------------------------
def test_shaker_defaults():
    lim = ShakerLimits()
    assert (lim.disp_m, lim.vel_m_s, lim.acc_m_s2) == (0.075, 0.838, 24.5)
    with pytest.raises(StudioInputError):
        ShakerLimits(disp_m=0.0)


def test_check_shaker_el_centro(el_centro):
    ok = check_shaker(el_centro.scaled_to_pga(0.2).time_scaled(1.0))
    assert isinstance(ok, ShakerCheck)
    assert ok.ok and ok.exceeded == ()
    assert ok.peak_acc_m_s2 == pytest.approx(0.2 * G_ACC)
    assert 0.0 < ok.peak_disp_m < 0.075 and 0.0 < ok.peak_vel_m_s < 0.838
    assert "within" in ok.message()

    bad = check_shaker(el_centro.scaled_to_pga(2.0))
    assert not bad.ok
    assert bad.exceeded == ("disp", "vel")
    # linear in amplitude: 10 times the 0.2 g peaks
    assert bad.peak_disp_m == pytest.approx(10 * ok.peak_disp_m, rel=1e-9)
    assert bad.peak_vel_m_s == pytest.approx(10 * ok.peak_vel_m_s, rel=1e-9)
    msg = bad.message()
    assert "disp" in msg and "vel" in msg and "75 mm" in msg and "0.838 m/s" in msg
    assert f"{bad.peak_disp_m * 1e3:.4g} mm" in msg

    # playing 4 times faster divides displacement by about 16: the paper's cases fit
    for pga in (0.2, 0.6):
        assert check_shaker(el_centro.scaled_to_pga(pga).time_scaled(4.0)).ok
    acc = check_shaker(el_centro.scaled_to_pga(3.0).time_scaled(8.0))
    assert acc.exceeded == ("acc",)
    tight = check_shaker(el_centro.scaled_to_pga(0.2), ShakerLimits(disp_m=0.01))
    assert tight.exceeded == ("disp",)


def test_check_shaker_scales_with_time_squared(el_centro):
    slow = check_shaker(el_centro.scaled_to_pga(0.2))
    fast = check_shaker(el_centro.scaled_to_pga(0.2).time_scaled(2.0))
    assert fast.peak_disp_m == pytest.approx(slow.peak_disp_m / 4, rel=1e-9)
    assert fast.peak_vel_m_s == pytest.approx(slow.peak_vel_m_s / 2, rel=1e-9)
