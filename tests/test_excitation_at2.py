"""Tests of studio.excitation.at2: the PEER NGA .AT2 reader, its header variants, and the
StudioInputError (naming the file and the line) for every malformed file."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from studio.errors import StudioInputError
from studio.excitation import G_ACC, load_record, read_at2


def write(tmp_path: Path, text: str, name: str = "rec.AT2", newline: str = "\n") -> Path:
    p = tmp_path / name
    p.write_bytes(text.replace("\n", newline).encode("ascii"))
    return p


HEAD = (
    "PEER NGA STRONG MOTION DATABASE RECORD\n"
    "Test event, 1/1/2000, Test station, 090\n"
    "ACCELERATION TIME SERIES IN UNITS OF G\n"
)


# ---------------------------------------------------------------------------------------------
# AT2 header variants
# ---------------------------------------------------------------------------------------------
VALUES_G = [0.9984852e-03, -1.1508800e-04, 0.0123, -0.25, 1.5e-2, 2.0e-3, -3.0e-3]


@pytest.mark.parametrize(
    "header4",
    [
        "NPTS=      7, DT=   .0100 SEC,",
        "NPTS=      7, DT=   .0100 SEC,          ",
        "NPTS=      7, DT=   .0100 SEC",
        "NPTS= 7, DT= 0.0100 SEC",
        "NPTS=7,DT=.01SEC",
        "DT= 0.01 SEC, NPTS= 7",
        "      7    0.0100    NPTS, DT",
        "7 0.01 NPTS DT",
    ],
)
def test_header_variants(tmp_path, header4):
    body = (
        "   .9984852E-03  -1.1508800E-04  0.0123  -.25  1.5E-02\n"
        "  2.0E-03 -3.0E-03\n"  # short last line
    )
    gm = read_at2(write(tmp_path, HEAD + header4 + "\n" + body))
    assert gm.n == 7
    assert gm.dt == 0.01
    np.testing.assert_allclose(gm.acc, np.array(VALUES_G) * G_ACC, rtol=1e-15)
    assert gm.name == "rec"


def test_plain_decimals_crlf_units_of_g_only_and_blank_lines(tmp_path):
    text = (
        "title\nstation\nUNITS OF G\nNPTS=  4, DT=  0.005 SEC\n"
        "0.0123 -0.5 1\n\n  2.25\n\n"
    )
    gm = read_at2(write(tmp_path, text, name="plain.at2", newline="\r\n"))
    assert gm.name == "plain"
    assert gm.dt == 0.005
    np.testing.assert_allclose(gm.acc, np.array([0.0123, -0.5, 1.0, 2.25]) * G_ACC, rtol=1e-15)


def test_fortran_d_exponent_and_run_together_fields(tmp_path):
    text = HEAD + "NPTS= 4, DT= 0.02 SEC\n 0.1D-02 -.5000000E-03-.2500000E-03 .1234567-100\n"
    gm = read_at2(write(tmp_path, text))
    np.testing.assert_allclose(
        gm.acc, np.array([1e-3, -5e-4, -2.5e-4, 0.1234567e-100]) * G_ACC, rtol=1e-15
    )


def test_single_value_per_line(tmp_path):
    vals = [0.001 * k for k in range(12)]
    text = HEAD + "NPTS= 12, DT= 0.01 SEC\n" + "\n".join(f"{v:.7E}" for v in vals) + "\n"
    gm = read_at2(write(tmp_path, text))
    np.testing.assert_allclose(gm.acc, np.array(vals) * G_ACC, rtol=1e-15)


# ---------------------------------------------------------------------------------------------
# AT2 malformed files: StudioInputError naming the file and the line
# ---------------------------------------------------------------------------------------------
GOOD4 = "NPTS=      3, DT=   .0100 SEC,\n"
MALFORMED = {
    "empty": ("", 1, "empty"),
    "blank": ("  \n\n", 1, "empty"),
    "no-units-line": ("title\nstation\n", 3, "units"),
    "no-npts-line": (HEAD, 4, "NPTS"),
    "garbage-npts-line": (HEAD + "hello world\n1 2 3\n", 4, "NPTS"),
    "unparseable-npts": (HEAD + "NPTS= abc, DT= .0100 SEC\n1 2 3\n", 4, "'abc'"),
    "unparseable-dt": (HEAD + "NPTS= 3, DT= x.01 SEC\n1 2 3\n", 4, "DT"),
    "missing-dt": (HEAD + "NPTS= 3\n1 2 3\n", 4, "DT"),
    "dt-zero": (HEAD + "NPTS= 3, DT= 0.0 SEC\n1 2 3\n", 4, "DT must be > 0"),
    "dt-negative": (HEAD + "NPTS= 3, DT= -.01 SEC\n1 2 3\n", 4, "DT must be > 0"),
    "npts-fraction": (HEAD + "NPTS= 3.5, DT= .01 SEC\n1 2 3\n", 4, "NPTS"),
    "non-numeric": (HEAD + GOOD4 + "0.1 0.2\n0.3 abc\n", 6, "'abc'"),
    "nan": (HEAD + GOOD4 + "0.1 NaN 0.3\n", 5, "'NaN'"),
    "inf": (HEAD + GOOD4 + "0.1 0.2\n-inf\n", 6, "'-inf'"),
    "overflow": (HEAD + GOOD4 + "0.1 0.2 1E999\n", 5, "inf"),
    "fewer": (HEAD + "NPTS= 5, DT= .01 SEC\n0.1 0.2\n0.3\n\n", 6, "found 3"),
    "more": (HEAD + GOOD4 + "0.1 0.2\n0.3 0.4\n0.5\n", 6, "found 5"),
    "header-only": (HEAD + GOOD4, 4, "found 0"),
    "units-cm": (
        "t\ns\nACCELERATION TIME SERIES IN UNITS OF CM/SEC/SEC\n" + GOOD4 + "1 2 3\n",
        3,
        "CM/SEC/SEC",
    ),
    "velocity-file": (
        "t\ns\nVELOCITY TIME SERIES IN UNITS OF CM/S\n" + GOOD4 + "1 2 3\n", 3, "CM/S"
    ),
    "no-units": ("t\ns\nACCELERATION TIME SERIES\n" + GOOD4 + "1 2 3\n", 3, "units"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_at2(tmp_path, case):
    text, line, fragment = MALFORMED[case]
    path = write(tmp_path, text, name=f"bad-{case}.AT2")
    with pytest.raises(StudioInputError) as err:
        read_at2(path)
    msg = str(err.value)
    assert f"bad-{case}.AT2" in msg
    assert re.search(rf"\bline {line}\b", msg), msg
    assert fragment in msg, msg


def test_malformed_file_via_load_record(tmp_path):
    path = write(tmp_path, HEAD + GOOD4 + "1 2\n", name="short.at2")
    with pytest.raises(StudioInputError, match=r"short\.at2: line 5: found 2 values"):
        load_record(str(path))
