"""Tests of studio.excitation.records: the packaged records, their names and aliases, and
load_record by name or path. Expected numbers come from the record files and the shipped README
(PGA), never from a previous run of the code under test."""

from __future__ import annotations

import numpy as np
import pytest

from studio.errors import StudioInputError
from studio.excitation import G_ACC, load_record, packaged_records, read_at2


# ---------------------------------------------------------------------------------------------
# packaged records
# ---------------------------------------------------------------------------------------------
def test_packaged_records_exist():
    recs = packaged_records()
    assert set(recs) == {"el-centro", "northridge"}
    assert recs["el-centro"].name == "RSN6_IMPVALL.I_I-ELC180.AT2"
    assert recs["northridge"].name == "NORTHR_MUL009.at2"
    assert all(p.is_file() for p in recs.values())
    assert (recs["el-centro"].parent / "README.md").is_file()


@pytest.mark.parametrize(
    "name, npts, pga_g",
    [("el-centro", 5372, 0.281), ("northridge", 2999, 0.416)],
)
def test_packaged_record_values(name, npts, pga_g):
    gm = load_record(name)
    assert gm.name == name
    assert gm.n == npts
    assert gm.dt == 0.01
    assert gm.duration == pytest.approx((npts - 1) * 0.01)
    assert gm.pga_g == pytest.approx(pga_g, abs=0.002)
    assert gm.pga == pytest.approx(gm.pga_g * G_ACC)
    assert gm.acc.dtype == np.float64 and gm.acc.ndim == 1
    assert gm.source.endswith(packaged_records()[name].name)


def test_el_centro_first_and_last_values(el_centro):
    # first and last values printed in the file, in g
    gm = el_centro
    assert gm.acc[0] == pytest.approx(0.9984852e-03 * G_ACC, rel=1e-12)
    assert gm.acc[-1] == pytest.approx(-0.1790158e-03 * G_ACC, rel=1e-12)


@pytest.mark.parametrize("alias", ["elcentro", "el_centro", "El-Centro", "EL CENTRO", "ElCentro"])
def test_record_aliases(alias, el_centro):
    assert load_record(alias) == el_centro


def test_northridge_upper_case_name():
    assert load_record("NORTHRIDGE").n == 2999


def test_load_record_by_path_uses_file_stem():
    path = packaged_records()["northridge"]
    for arg in (path, str(path)):
        gm = load_record(arg)
        assert gm.name == "NORTHR_MUL009"
        assert gm.n == 2999
    assert read_at2(path).name == "NORTHR_MUL009"


def test_unknown_record_lists_available_names():
    with pytest.raises(StudioInputError) as err:
        load_record("kobe")
    msg = str(err.value)
    assert "kobe" in msg and "el-centro" in msg and "northridge" in msg


def test_missing_file_is_an_input_error(tmp_path):
    missing = tmp_path / "nothere.AT2"
    with pytest.raises(StudioInputError, match="nothere.AT2"):
        load_record(str(missing))
    with pytest.raises(StudioInputError, match="nothere.AT2"):
        read_at2(missing)
