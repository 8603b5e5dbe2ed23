"""Study specs, case expansion, seeds, plant variants, single cases, batching and storage (no Dask)."""

import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from studio.errors import StudioInputError
from studio.excitation import packaged_records
from studio.models.structure import ShearBuilding
from studio.simulation.simulate import build_plant, simulate
from studio.simulation.variants import PlantVariant, apply_variant
from studio.study import CaseStore, load_spec, make_batches, plan_study, run_batch, spec_from_dict
from studio.study.runner import run_study_case
from studio.simulation.variants import story_stiffnesses
from studio.study.progress import ProgressBar

ROOT = Path(__file__).resolve().parent.parent


def small_spec(**over):
    data = {
        "study": {"name": "t", "seed": 5, "controllers": ["without", "passive:4", "passive:8"]},
        "records": {"stochastic": {"n": 3, "seed": 1, "duration_s": 6.0}},
        "intensity": {"pga_g": [0.2, 0.4]},
        "uncertainty": {"samples": 3, "mass_pct": 10.0, "stiffness_pct": 10.0, "damper_pct": 20.0,
                        "sensor_noise": True},
    }
    for table, fields in over.items():
        data.setdefault(table, {}).update(fields)
    return spec_from_dict(data, source="t.toml")


def write_spec(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


GOOD = """
[study]
controllers = ["without", "passive:4"]
[records]
names = ["el-centro"]
[intensity]
pga_g = [0.2]
"""


@pytest.mark.parametrize("edit, field", [
    (("[study]", "[study]\nseed = -2"), "[study] seed"),
    (("[study]", "[study]\nmetrics = ['peak_acc']"), "[study] metrics[0]"),
    (("[study]", "[study]\nbatch_size = 0"), "[study] batch_size"),
    (("[study]", "[study]\npassive_reference = 'passive:2'"), "[study] passive_reference"),
    (("[study]", "[study]\ncolour = 'red'"), "[study] unknown field(s) colour"),
    (("controllers = [\"without\", \"passive:4\"]", "controllers = ['without', 'without']"), "[study] controllers"),
    (("controllers = [\"without\", \"passive:4\"]", "controllers = ['passive:12']"), "[study] controllers[0]"),
    (("controllers = [\"without\", \"passive:4\"]", "controllers = ['fuzzy']"), "[study] controllers[0]"),
    (("pga_g = [0.2]", "pga_g = [0.2, -0.1]"), "[intensity] pga_g[1]"),
    (("pga_g = [0.2]", "pga_g = 'high'"), "[intensity] pga_g"),
    (("pga_g = [0.2]", "time_scale = 4"), "[intensity] missing field 'pga_g'"),
    (("pga_g = [0.2]", "pga_g = [0.2]\ntime_scale = [0]"), "[intensity] time_scale[0]"),
    (("names = [\"el-centro\"]", "names = ['kobe']"), "[records] names[0]"),
    (("names = [\"el-centro\"]", "files = ['missing.AT2']"), "[records] files[0]"),
    (("names = [\"el-centro\"]", "folders = ['nowhere']"), "[records] folders[0]"),
    (("names = [\"el-centro\"]", ""), "[records] lists no records"),
    (("names = [\"el-centro\"]", "names = ['el-centro', 'El_Centro']"), "[records] names[1]"),
    (("names = [\"el-centro\"]", "[[records.stochastic]]\nseed = 1"), "missing field 'n'"),
    (("names = [\"el-centro\"]", "[[records.stochastic]]\nn = 2\npga_g = 0.3"), "[[records.stochastic]] #1"),
    (("names = [\"el-centro\"]", "[[records.stochastic]]\nn = 2\nenvelope = [1, 2]"), "envelope"),
    (("names = [\"el-centro\"]", "[[records.stochastic]]\nn = 2\nduration_s = 0"), "duration_s"),
    (("[intensity]", "[uncertainty]\nmass_pct = 150\n[intensity]"), "[uncertainty] mass_pct"),
    (("[intensity]", "[uncertainty]\nsamples = 3\n[intensity]"), "[uncertainty] samples"),
    (("[intensity]", "[uncertainty]\ndamper_pct = {f_q = 5}\n[intensity]"), "[uncertainty] damper_pct.f_q"),
    (("[intensity]", "[uncertainty]\nsensor_noise = 1\n[intensity]"), "[uncertainty] sensor_noise"),
    (("[intensity]", "[sweep]\nx = 1\n[intensity]"), "unknown table(s) sweep"),
    (("[intensity]", "[intensity"), "not valid TOML"),
])
def test_bad_spec_names_file_and_field(tmp_path, edit, field):
    path = write_spec(tmp_path, GOOD.replace(*edit))
    with pytest.raises(StudioInputError) as err:
        plan_study(load_spec(path))
    assert str(path) in str(err.value) and field in str(err.value), str(err.value)


def test_good_spec_and_example_expand_to_the_full_product(tmp_path):
    plan = plan_study(load_spec(write_spec(tmp_path, GOOD)))
    assert [c.key for c in plan.cases] == ["el-centro|pga=0.2|ts=%g|u=0|without" % plan.problem.simulation.time_scale,
                                           "el-centro|pga=0.2|ts=%g|u=0|passive:4" % plan.problem.simulation.time_scale]
    assert plan.passive_reference == "passive:4" and plan.without_reference == "without"

    spec = load_spec(ROOT / "examples" / "study.toml")
    plan = plan_study(spec)
    assert len(plan.records) == 22 and plan.time_scales == (plan.problem.simulation.time_scale,)
    assert plan.n_cases == 22 * 4 * 4 * 4
    assert len({c.key for c in plan.cases}) == len({c.case_id for c in plan.cases}) == plan.n_cases
    assert plan.variants[0].nominal and not plan.variants[1].nominal  # include_nominal
    assert all(c.noise_seed is not None for c in plan.cases)


def test_records_from_a_folder_and_files(tmp_path):
    folder = tmp_path / "recs"
    folder.mkdir()
    src = packaged_records()
    shutil.copy(src["el-centro"], folder / "a_one.AT2")
    shutil.copy(src["northridge"], folder / "b_two.at2")
    (folder / "notes.txt").write_text("not a record")
    spec = spec_from_dict({"records": {"folders": ["recs"], "files": [str(src["el-centro"])]},
                           "intensity": {"pga_g": 0.3}, "study": {"controllers": ["passive:4"]}},
                          source="f.toml", base_dir=tmp_path)
    plan = plan_study(spec)
    assert list(plan.records) == ["RSN6_IMPVALL.I_I-ELC180", "a_one", "b_two"]
    assert np.array_equal(plan.records["a_one"].acc, plan.records["RSN6_IMPVALL.I_I-ELC180"].acc)
    (folder / "a_one.AT2").write_text("garbage\n")
    with pytest.raises(StudioInputError, match=r"f.toml: \[records\] folders\[0\] \(a_one.AT2\)"):
        plan_study(spec)
    for f in folder.glob("*"):
        f.unlink()
    with pytest.raises(StudioInputError, match="no .AT2 files"):
        plan_study(spec)


def test_seeds_and_plants_do_not_depend_on_order_or_study_size():
    big = plan_study(small_spec())
    small = plan_study(small_spec(study={"controllers": ["passive:8"]}, intensity={"pga_g": [0.4]},
                                  records={"stochastic": {"n": 2, "seed": 1, "duration_s": 6.0}}))
    by_key = {c.key: c for c in big.cases}
    for c in small.cases:  # the same case in a smaller study: same id, seed and plant
        assert by_key[c.key] == c
    # paired: every controller and record of a sample sees the same plant; noise paired per case
    for c in big.cases:
        assert c.variant == big.variants[c.sample]
    groups = {}
    for c in big.cases:
        groups.setdefault(c.key.rsplit("|", 1)[0], set()).add(c.noise_seed)
    assert all(len(s) == 1 for s in groups.values()) and len({next(iter(s)) for s in groups.values()}) == len(groups)
    assert len({big.variants[u] for u in big.variants}) == 3
    other = plan_study(small_spec(study={"seed": 6}))
    assert other.variants[0] != big.variants[0]
    assert {c.case_id for c in other.cases}.isdisjoint(c.case_id for c in big.cases)


def test_uncertainty_draws_stay_in_their_bounds(problem):
    spec = small_spec(uncertainty={"samples": 200, "mass_pct": 10.0, "stiffness_pct": 5.0,
                                   "damper_pct": {"f_a": 30.0, "c_0": 10.0}, "sensor_noise": False},
                      records={"stochastic": {"n": 1, "seed": 1, "duration_s": 2.0}}, intensity={"pga_g": [0.2]})
    plan = plan_study(spec)
    mass = np.array([v.mass_factors for v in plan.variants.values()])
    stiff = np.array([v.stiffness_factors for v in plan.variants.values()])
    damp = {k: np.array([dict(v.damper_factors)[k] for v in plan.variants.values()]) for k in problem.damper.params}
    assert mass.shape == (200, 3) and stiff.shape == (200, 3)
    assert 0.9 <= mass.min() < 0.92 and 1.08 < mass.max() <= 1.1 and abs(mass.mean() - 1) < 0.01
    assert 0.95 <= stiff.min() and stiff.max() <= 1.05
    assert 0.7 <= damp["f_a"].min() < 0.75 and 1.25 < damp["f_a"].max() <= 1.3
    assert damp["c_0"].min() >= 0.9 and damp["c_0"].max() <= 1.1
    assert np.all(damp["f_b"] == 1.0) and np.all(damp["v_0"] == 1.0)
    # independent streams: the mass draws do not change when the damper uncertainty changes
    plan2 = plan_study(small_spec(uncertainty={"samples": 200, "mass_pct": 10.0, "stiffness_pct": 5.0},
                                  records={"stochastic": {"n": 1, "seed": 1, "duration_s": 2.0}},
                                  intensity={"pga_g": [0.2]}))
    assert np.array_equal(mass, np.array([v.mass_factors for v in plan2.variants.values()]))


def test_plant_variants_change_the_physics_as_they_should(problem):

    f0 = ShearBuilding.from_spec(problem.structure).modal().undamped_frequencies_hz
    k = story_stiffnesses(problem.structure.stiffness)
    np.testing.assert_allclose(k, [1057.0, 1218.6, 1497.7])
    stiff, _ = apply_variant(problem, PlantVariant((1.0,) * 3, (1.21,) * 3, ()))
    heavy, _ = apply_variant(problem, PlantVariant((1.44,) * 3, (1.0,) * 3, ()))
    np.testing.assert_allclose(ShearBuilding.from_spec(stiff.structure).modal().undamped_frequencies_hz, 1.1 * f0)
    np.testing.assert_allclose(ShearBuilding.from_spec(heavy.structure).modal().undamped_frequencies_hz, f0 / 1.2)
    soft_iso, _ = apply_variant(problem, PlantVariant((1.0,) * 3, (0.5, 1.0, 1.0), ()))
    np.testing.assert_allclose(story_stiffnesses(soft_iso.structure.stiffness), [528.5, 1218.6, 1497.7])
    _, params = apply_variant(problem, PlantVariant((), (), (("f_a", 1.2), ("c_0", 0.9))))
    assert params["f_a"] == pytest.approx(1.2 * problem.damper.params["f_a"])
    assert params["c_0"] == pytest.approx(0.9 * problem.damper.params["c_0"])
    assert params["f_b"] == problem.damper.params["f_b"]


def test_study_case_equals_a_direct_simulation(problem):
    plan = plan_study(small_spec())
    case = next(c for c in plan.cases if c.controller == "passive:4" and c.sample == 1 and c.pga_g == 0.4)
    row = run_study_case(plan.problem, plan.records[case.record], case, plan.setups["passive:4"])
    variant, params = apply_variant(plan.problem, case.variant)
    motion = plan.records[case.record].scaled_to_pga(0.4).time_scaled(case.time_scale)
    res = simulate(variant, motion, plan.setups["passive:4"],
                   plant=build_plant(variant, damper_params=params), noise_seed=case.noise_seed)
    assert row["status"] == "ok" and row["key"] == case.key
    assert row["peak_acc2_cm_s2"] == 100 * np.max(np.abs(res["acc_floor2"]))
    assert row["rms_drift_cm"] == pytest.approx(100 * np.sqrt(np.mean(res["drift_base"] ** 2)), rel=1e-12)
    assert row["peak_voltage_v"] == pytest.approx(4.0)
    assert row["mass_f1"] == case.variant.mass_factors[1]
    # the perturbation matters: the nominal plant with the same noise gives another response
    nominal = simulate(plan.problem, motion, plan.setups["passive:4"], noise_seed=case.noise_seed)
    assert abs(100 * np.max(np.abs(nominal["acc_floor2"])) - row["peak_acc2_cm_s2"]) > 1e-3
    # the structure without damper carries no damper force and no voltage
    case0 = next(c for c in plan.cases if c.controller == "without")
    row0 = run_study_case(plan.problem, plan.records[case0.record], case0, plan.setups["without"])
    assert row0["peak_force_n"] == 0.0 and row0["peak_voltage_v"] == 0.0 and row0["peak_drift_cm"] > 0.05


def test_batches_keep_order_and_never_mix_records():
    plan = plan_study(small_spec())
    for size in (1, 4, 7, 100):
        batches = make_batches(plan.cases, size)
        assert [c for b in batches for c in b] == plan.cases
        assert all(1 <= len(b) <= size and len({c.record for c in b}) == 1 for b in batches)
    rows = run_batch(plan.problem, plan.records, plan.cases[:3], {k: plan.controller_specs[k] for k in plan.setups})
    assert [r["key"] for r in rows] == [c.key for c in plan.cases[:3]] and all(r["status"] == "ok" for r in rows)


def test_store_writes_each_case_once_atomically(tmp_path):
    store = CaseStore(tmp_path)
    row = {"case_id": "abc", "key": "k", "x": float("nan"), "y": np.float64(2.5), "n": np.int64(3)}
    assert store.write(row) and not store.write({**row, "y": 9.0})
    assert store.ids() == {"abc"} and not list(store.dir.glob(".*"))
    back = store.read("abc")
    assert back["y"] == 2.5 and back["n"] == 3 and back["x"] is None
    json.loads((store.dir / "abc.json").read_text())  # strict JSON (NaN stored as null)
    (store.dir / "bad.json").write_text("{trunc")
    assert store.read("bad") is None and store.read("missing") is None


def test_progress_bar_without_a_terminal_prints_tenths():
    buf = io.StringIO()
    bar = ProgressBar(100, initial=20, label="s", stream=buf)
    for _ in range(80):
        bar.update(1)
    bar.close()
    lines = buf.getvalue().splitlines()
    # one progress display for every command: "[label section/sections] what [bar] done/total ..."
    assert 8 <= len(lines) <= 10 and lines[0].startswith("[s 1/1] cases [")
    assert "20/100 cases (20 stored, 0 new)" in lines[0]
    assert "100/100 cases (20 stored, 80 new)" in lines[-2] and "done, 100 cases" in lines[-1]


def test_problem_from_the_spec_and_outputs_without_dask(tmp_path):
    """A spec's own problem file (relative path), two time scales, and the tables and figures
    written from stored rows."""
    from studio.problem import default_problem, default_problem_path
    from studio.study import CaseStore, write_outputs

    text = default_problem_path().read_text().replace("c_0 = 26.7", "c_0 = 40.0")
    (tmp_path / "stiff_damper.toml").write_text(text)
    spec = spec_from_dict({"study": {"problem": "stiff_damper.toml", "controllers": ["without", "passive:4"]},
                           "records": {"stochastic": {"n": 1, "seed": 2, "duration_s": 4.0}},
                           "intensity": {"pga_g": [0.3], "time_scale": [2.0, 4.0]}}, source="p.toml", base_dir=tmp_path)
    plan = plan_study(spec)
    assert plan.problem.damper.params["c_0"] == 40.0 and plan.time_scales == (2.0, 4.0)
    assert [c.key for c in plan.cases] == ["kt-000|pga=0.3|ts=2|u=0|without", "kt-000|pga=0.3|ts=2|u=0|passive:4",
                                           "kt-000|pga=0.3|ts=4|u=0|without", "kt-000|pga=0.3|ts=4|u=0|passive:4"]
    store = CaseStore(tmp_path / "out")
    for row in run_batch(plan.problem, plan.records, plan.cases, plan.setups):
        store.write(row)
    result = write_outputs(plan, tmp_path / "out")
    assert len(result.rows) == 4 and set(result.rows["duration_s"].round(3)) == {2.0, 1.0}
    assert len(result.summary_by_pga) == 2 * 2 * 3
    for m in spec.metrics:
        assert (tmp_path / "out" / "figures" / f"box_{m}.png").stat().st_size > 10_000
    # the default problem gives other case ids: results of one problem are never reused for another
    other = plan_study(spec, problem=default_problem())
    assert {c.case_id for c in other.cases}.isdisjoint(c.case_id for c in plan.cases)
