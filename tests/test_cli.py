"""The CLI contract: commands, JSON keys, one-line errors with exit status 2."""

import json

import pytest

from studio.cli import main

CASE_KEYS = {"record", "pga_g", "controller", "peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm", "rms_drift_cm",
             "peak_voltage_v"}


def test_simulate_json_keys(capsys):
    assert main(["simulate", "--record", "el-centro", "--pga", "0.2", "--controller", "passive:4", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert CASE_KEYS <= set(row)
    assert row["controller"] == "passive" and row["peak_voltage_v"] == 4.0
    assert row["peak_ground_acc_cm_s2"] == pytest.approx(196.2, rel=0.01)


def test_simulate_user_at2_file(tmp_path, capsys):
    from studio.excitation import packaged_records

    src = packaged_records()["northridge"]
    dst = tmp_path / "my_record.at2"
    dst.write_bytes(src.read_bytes())
    assert main(["simulate", "--record", str(dst), "--pga", "0.3", "--time-scale", "4", "--controller", "without",
                 "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["record"].endswith("my_record.at2") and row["time_scale"] == 4.0 and row["peak_voltage_v"] == 0.0


def test_modal_and_records(capsys):
    assert main(["modal", "--json"]) == 0
    modal = json.loads(capsys.readouterr().out)
    assert modal["frequencies_hz"][0] == pytest.approx(2.078, abs=1e-3)
    assert main(["records", "--json"]) == 0
    names = {r["name"] for r in json.loads(capsys.readouterr().out)}
    assert {"el-centro", "northridge"} <= names


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--record", "atlantis", "--pga", "0.2"], "unknown record 'atlantis'"),
    (["simulate", "--record", "el-centro", "--pga", "0"], "pga must be a positive"),
    (["simulate", "--record", "el-centro", "--pga", "0.2", "--controller", "psychic"], "unknown controller 'psychic'"),
    (["simulate", "--record", "el-centro", "--pga", "0.2", "--controller", "passive:12"], "voltage must be in"),
    (["simulate", "--record", "el-centro", "--pga", "0.2", "--time-scale", "-1"], "time scale must be positive"),
    (["modal", "--problem", "missing.toml"], "problem file not found"),
])
def test_bad_input_one_line_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_malformed_at2_named(tmp_path, capsys):
    bad = tmp_path / "broken.AT2"
    bad.write_text("title\nevent\nACCELERATION TIME SERIES IN UNITS OF G\nNPTS= 3, DT= .01 SEC\n0.1 abc 0.2\n")
    assert main(["simulate", "--record", str(bad), "--pga", "0.2"]) == 2
    err = capsys.readouterr().err
    assert "broken.AT2" in err and "line 5" in err


def test_simulate_json_per_floor_per_damper_and_benchmark_indices(capsys):
    argv = ["simulate", "--problem", "problems/dyke1996_three_story.toml", "--record", "el-centro", "--pga", "0.348",
            "--controller", "passive:2.25", "--json"]
    assert main(argv) == 0
    row = json.loads(capsys.readouterr().out)
    pf, pd = row["per_floor"], row["per_damper"]
    assert pf["levels"] == ["floor1", "floor2", "floor3"] and pd["dampers"] == ["damper"]
    for key in ("peak_disp_cm", "peak_interstory_drift_cm", "peak_abs_acc_cm_s2", "rms_disp_cm",
                "rms_interstory_drift_cm", "rms_abs_acc_cm_s2"):
        assert len(pf[key]) == 3 and all(v > 0 for v in pf[key]), key
    assert pf["peak_abs_acc_cm_s2"][2] == row["peak_acc2_cm_s2"] and pd["peak_force_n"][0] == row["peak_force_n"]
    assert set(row["j_indices"]) == {f"J{i}" for i in range(1, 10)}
    assert 0 < row["j_indices"]["J3"] < 0.3  # the damper at full voltage holds the first floor


def test_check_reports_what_a_problem_allows(capsys):
    assert main(["check", "--problem", "problems/dyke1996_three_story.toml", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["structure"]["kind"] == "fixed-base" and r["structure"]["loop"]["ok"]
    assert r["controllers"]["clipped_optimal"] == "ok" and "Bingham" in r["controllers"]["lpv"]
    assert [c["measure"] for c in r["sensors"]["channels"]][-1] == "damper-force"
    assert main(["check"]) == 0
    assert "controllers:" in capsys.readouterr().out
