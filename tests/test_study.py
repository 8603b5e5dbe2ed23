"""Studies on a real dask.distributed LocalCluster: results, summary, worker independence,
a worker killed mid-study, resume after an interruption, a case that kills its worker, the CLI."""

import dataclasses
import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from dask.distributed import Client, LocalCluster

from studio.controllers import registry
from studio.controllers.base import PythonController
from studio.study import CaseStore, run_batch, run_study, spec_from_dict
from studio.metrics import METRICS

METRIC_COLS = list(METRICS)


def spec_data():
    return {
        "study": {"name": "dask-test", "seed": 11, "controllers": ["without", "passive:4", "passive:8"],
                  "batch_size": 4, "metrics": ["peak_acc2_cm_s2", "peak_drift_cm"]},
        "records": {"stochastic": {"n": 4, "seed": 3, "duration_s": 8.0}},
        "intensity": {"pga_g": [0.2, 0.4]},
        "uncertainty": {"samples": 2, "mass_pct": 10.0, "damper_pct": 20.0, "sensor_noise": True},
    }


@pytest.fixture(scope="module")
def spec():
    return spec_from_dict(spec_data(), source="dask-test.toml")


@pytest.fixture(scope="module")
def quick_spec(spec):
    """The same cases without figures (they do not change the case ids)."""
    return dataclasses.replace(spec, figures=False)


@pytest.fixture(scope="module")
def client():
    cluster = LocalCluster(n_workers=3, threads_per_worker=1, processes=True, dashboard_address=":0")
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def reference(spec, client, tmp_path_factory):
    """The whole study, run once on the 3-worker cluster."""
    return run_study(spec, tmp_path_factory.mktemp("ref"), client=client, progress=False)


def test_study_page_in_a_browser(reference, tmp_path):
    """The study's index.html: a section per metric with its take-away from the study's numbers,
    every figure embedded with a caption; in Chromium no console message, every image decoded,
    every table there, not blank."""
    from browser import check_page, chromium

    from studio.report.labels import controller_name
    from studio.study.page import write_page

    import html as htmllib

    page = write_page(reference)
    html = htmllib.unescape(page.read_text())
    assert html.count("<img ") == len(list((reference.out_dir / "figures").glob("*.png"))) == 4
    assert html.count('class="takeaway"') == 3 and "Passive 8 V" in html and "passive:8" not in html
    s = reference.summary
    best = s[s["metric"] == "peak_acc2_cm_s2"].sort_values("median").iloc[0]
    assert f"the lowest median is {controller_name(best['controller'])}'s ({best['median']:.3g})" in html
    if chromium() is None:
        pytest.skip("chromium not installed (.ci/setup-system)")
    check_page(page, tmp_path)


def metrics_by_key(rows: pd.DataFrame) -> pd.DataFrame:
    return rows.set_index("key")[METRIC_COLS].sort_index()


def assert_each_case_stored_once(out: Path, plan):
    files = sorted((out / "cases").iterdir())
    assert not [f for f in files if f.name.startswith(".")], "temporary files left behind"
    assert sorted(f.stem for f in files) == sorted(c.case_id for c in plan.cases)
    store = CaseStore(out)
    keys = [store.read(c.case_id)["key"] for c in plan.cases]
    assert keys == [c.key for c in plan.cases] and len(set(keys)) == len(keys)


def test_study_outputs_summary_and_physics(reference, spec):
    r = reference
    plan = r.plan
    assert plan.n_cases == 4 * 2 * 3 * 2 == len(r.rows) and r.computed == 48 and r.reused == 0 and r.failed == 0
    assert r.workers == 3
    assert_each_case_stored_once(r.out_dir, plan)
    assert set(r.rows["worker"]) and r.rows["worker"].nunique() >= 2  # the work was spread
    for name in ("cases_csv", "cases_parquet", "summary_csv", "summary_by_pga_csv", "summary_txt", "manifest"):
        assert r.files[name].stat().st_size > 0
    for m in spec.metrics:
        for kind in ("box", "pga"):
            png = r.out_dir / "figures" / f"{kind}_{m}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    pq = pd.read_parquet(r.files["cases_parquet"])
    csv = pd.read_csv(r.files["cases_csv"])
    pd.testing.assert_frame_equal(metrics_by_key(pq), metrics_by_key(r.rows))
    np.testing.assert_allclose(metrics_by_key(csv).to_numpy(), metrics_by_key(r.rows).to_numpy(), rtol=1e-12)

    # the summary, recomputed independently from the rows
    rows = r.rows.set_index(["record", "pga_g", "time_scale", "sample", "controller"])
    for _, s in r.summary.iterrows():
        mine = rows.xs(s["controller"], level="controller")[s["metric"]]
        ratio_p = mine / rows.xs("passive:4", level="controller")[s["metric"]]
        ratio_w = mine / rows.xs("without", level="controller")[s["metric"]]
        assert s["n"] == 16 and s["median"] == pytest.approx(mine.median())
        assert s["median_vs_passive"] == pytest.approx(ratio_p.median())
        assert s["worst_vs_passive"] == pytest.approx(ratio_p.max())
        assert s["median_vs_without"] == pytest.approx(ratio_w.median())
        assert s["worst_vs_without"] == pytest.approx(ratio_w.max())
    by = r.summary.set_index(["controller", "metric"])
    assert by.loc[("passive:4", "peak_drift_cm"), "worst_vs_passive"] == 1.0
    # physics: the MR damper cuts the base drift of the isolated structure in every case, and
    # a higher constant voltage cuts it further
    assert by.loc[("passive:4", "peak_drift_cm"), "worst_vs_without"] < 0.8
    assert by.loc[("passive:8", "peak_drift_cm"), "median_vs_passive"] < 1.0
    text = r.files["summary_txt"].read_text()
    assert "passive reference: passive:4" in text and "peak_drift_cm" in text and "by PGA" in text
    assert len(r.summary_by_pga) == 3 * 2 * 2


def test_results_do_not_depend_on_the_workers(reference):
    """The same cases run serially in this process give bit-identical metrics."""
    plan = reference.plan
    serial = run_batch(plan.problem, plan.records, plan.cases[::-1], plan.setups)
    mine = pd.DataFrame(serial).set_index("key")[METRIC_COLS].sort_index()
    pd.testing.assert_frame_equal(mine, metrics_by_key(reference.rows), check_exact=True)


def test_a_worker_killed_mid_study(quick_spec, client, reference, tmp_path):
    import threading

    pids_before = client.run(os.getpid)
    killed, progress, finished = {}, {"done": 0, "total": None}, threading.Event()

    def kill_the_first_busy_worker():
        # polled from the start, not from the progress callback: on a loaded host the batches can
        # all finish before the first callback runs, and then no worker is busy at any callback
        while not killed and not finished.is_set():
            busy = [w for w, tasks in client.processing().items() if tasks and w in pids_before]
            if busy:
                killed.update(worker=busy[0], pid=pids_before[busy[0]], done=progress["done"])
                os.kill(pids_before[busy[0]], signal.SIGKILL)
            time.sleep(0.005)

    watcher = threading.Thread(target=kill_the_first_busy_worker, daemon=True)
    watcher.start()
    try:
        r = run_study(quick_spec, tmp_path, client=client, progress=False,
                      on_progress=lambda done, total: progress.update(done=done, total=total))
    finally:
        finished.set()
        watcher.join(10)
    assert killed and killed["done"] < r.plan.n_cases, "no worker was killed mid-study"
    assert r.computed == r.plan.n_cases and r.failed == 0
    assert_each_case_stored_once(tmp_path, r.plan)
    pd.testing.assert_frame_equal(metrics_by_key(r.rows), metrics_by_key(reference.rows), check_exact=True)
    deadline = time.time() + 30
    while len(client.scheduler_info()["workers"]) < 3 and time.time() < deadline:  # the nanny restarts it
        time.sleep(0.2)
    assert killed["pid"] not in client.run(os.getpid).values()


def test_resume_after_an_interruption_computes_only_the_missing_cases(quick_spec, client, reference, tmp_path):
    spec = quick_spec

    def interrupt(done, total):
        if done >= 12:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(spec, tmp_path, client=client, progress=False, on_progress=interrupt)
    first = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in (tmp_path / "cases").glob("*.json")}
    assert 12 <= len(first) < 48 and not list((tmp_path / "cases").glob(".*"))
    time.sleep(0.01)

    r = run_study(spec, tmp_path, client=client, progress=False)
    assert r.reused == len(first) and r.computed == 48 - len(first)
    assert_each_case_stored_once(tmp_path, r.plan)
    # the stored cases were not rewritten, and the new run computed exactly the others
    for name, (mtime, data) in first.items():
        p = tmp_path / "cases" / name
        assert p.stat().st_mtime_ns == mtime and p.read_bytes() == data
    token1 = json.loads(next(iter(first.values()))[1])["run_token"]
    from_first = r.rows["case_id"].isin([name[:-5] for name in first])
    assert (r.rows.loc[from_first, "run_token"] == token1).all()
    assert r.rows.loc[~from_first, "run_token"].nunique() == 1 and (r.rows.loc[~from_first, "run_token"] != token1).all()
    pd.testing.assert_frame_equal(metrics_by_key(r.rows), metrics_by_key(reference.rows), check_exact=True)

    again = run_study(spec, tmp_path, client=client, progress=False)  # nothing left: no computing
    assert again.computed == 0 and again.reused == 48 and again.workers == 0

    # a case stored as failed is kept on resume, and recomputed with retry_failed
    victim = r.plan.cases[5]
    path = tmp_path / "cases" / f"{victim.case_id}.json"
    failed = {**CaseStore(tmp_path).read(victim.case_id), "status": "error", "peak_acc2_cm_s2": None}
    path.write_text(json.dumps(failed))
    assert run_study(spec, tmp_path, client=client, progress=False).failed == 1
    retried = run_study(spec, tmp_path, client=client, progress=False, retry_failed=True)
    assert retried.computed == 1 and retried.failed == 0
    pd.testing.assert_frame_equal(metrics_by_key(retried.rows), metrics_by_key(reference.rows), check_exact=True)


class CrashOnStep(PythonController):
    """A Python-loop controller that kills the process running it (a segfaulting C library, say)."""

    name = "crash"

    def step(self, measurements):
        os._exit(13)


def test_a_case_that_kills_its_worker_is_stored_as_failed(tmp_path, monkeypatch):
    import dask

    monkeypatch.setitem(registry._FACTORIES, "crash", lambda problem, arg: CrashOnStep())
    data = spec_data()
    data["study"].update(controllers=["without", "crash", "passive:4"], batch_size=4, figures=False)
    data["records"]["stochastic"]["n"] = 1
    data["intensity"]["pga_g"] = [0.3]
    data["uncertainty"] = {}
    spec = spec_from_dict(data, source="crash.toml")
    # the first death of a worker fails the tasks on it (KilledWorker): the batch is split, the
    # crashing case is tried alone 3 times, its innocent neighbours complete
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(n_workers=3, threads_per_worker=1, processes=True, dashboard_address=":0")
        c = Client(cluster)
        try:
            r = run_study(spec, tmp_path, client=c, progress=False)
        finally:
            c.close()
            cluster.close()
    assert_each_case_stored_once(tmp_path, r.plan)
    status = r.rows.set_index("controller")["status"].to_dict()
    assert status == {"without": "ok", "crash": "error", "passive:4": "ok"}
    crash = r.rows[r.rows["controller"] == "crash"].iloc[0]
    assert "KilledWorker: the case killed its worker 3 times" in crash["error"] and np.isnan(crash["peak_acc2_cm_s2"])
    assert r.failed == 1 and r.summary.set_index(["controller", "metric"]).loc[("crash", "peak_drift_cm"), "n"] == 0


def test_cli_sweep_runs_a_local_cluster_and_resumes(tmp_path, capsys, client):
    from studio.cli import main

    spec = tmp_path / "tiny.toml"
    spec.write_text("""
[study]
controllers = ["without", "passive:4"]
figures = false
[records]
[[records.stochastic]]
n = 2
seed = 4
duration_s = 4.0
[intensity]
pga_g = [0.3]
""")
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "4 cases: 4 computed, 0 reused, 0 failed" in text and "on 2 workers" in text
    assert len(pd.read_csv(out / "cases.csv")) == 4 and not (out / "figures").exists()
    from studio.study.spec import DEFAULT_METRICS

    assert (out / "index.html").read_text().count('class="takeaway"') == 1 + len(DEFAULT_METRICS)
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress"]) == 0
    assert "4 cases: 0 computed, 4 reused" in capsys.readouterr().out
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "0"]) == 2
    assert "--workers must be >= 1" in capsys.readouterr().err
    # the same study on an existing cluster, by its scheduler's address, gives the same rows
    address = client.scheduler.address
    assert main(["sweep", str(spec), "--out", str(tmp_path / "remote"), "--scheduler", address, "--no-progress"]) == 0
    assert "4 cases: 4 computed, 0 reused, 0 failed" in capsys.readouterr().out
    pd.testing.assert_frame_equal(metrics_by_key(pd.read_parquet(tmp_path / "remote" / "cases.parquet")),
                                  metrics_by_key(pd.read_parquet(out / "cases.parquet")), check_exact=True)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "x"), "--scheduler", address, "--workers", "2"]) == 2
    assert "--workers applies to the local cluster only" in capsys.readouterr().err


def test_a_study_of_a_three_storey_frame_has_per_floor_columns_and_the_benchmark_indices(client, tmp_path):
    from studio.problem import load_problem

    problem = load_problem(Path(__file__).resolve().parent.parent / "problems" / "dyke1996_three_story.toml")
    spec = spec_from_dict({"study": {"name": "dyke", "controllers": ["without", "passive:0", "passive:2.25"],
                                     "figures": False, "metrics": ["peak_acc2_cm_s2"]},
                           "records": {"names": ["el-centro"]}, "intensity": {"pga_g": [0.2, 0.348]}},
                          source="dyke-study.toml")
    res = run_study(spec, tmp_path, problem=problem, client=client, progress=False)
    rows = res.rows
    assert (rows["status"] == "ok").all()
    for level in ("floor1", "floor2", "floor3"):
        assert rows[f"peak_abs_acc_cm_s2[{level}]"].notna().all()
    assert rows["damper_peak_force_n[damper]"].notna().all()
    on = rows[rows["controller"] == "passive:2.25"]
    without = rows[rows["controller"] == "without"]
    assert (without["J1"] == 1.0).all() and (on["J3"] < 0.3).all()
    # paired: the ratio of the per-case metrics to the same case without damper
    for _, r in on.iterrows():
        w = without[without["pga_g"] == r["pga_g"]].iloc[0]
        assert r["J5"] == pytest.approx(r["peak_superstructure_acc_cm_s2"] / w["peak_superstructure_acc_cm_s2"])
    assert "J9" in pd.read_csv(tmp_path / "cases.csv").columns


def test_a_study_with_two_dampers_and_plant_uncertainty(client, tmp_path):
    import copy
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_multi_damper import TWO_DAMPERS

    from studio.problem import problem_from_dict

    two = problem_from_dict(copy.deepcopy(TWO_DAMPERS), "two.toml")
    spec = spec_from_dict({"study": {"name": "two", "controllers": ["without", "passive:4,6"], "figures": False,
                                     "metrics": ["peak_acc2_cm_s2"]},
                           "records": {"stochastic": {"n": 1, "seed": 2, "duration_s": 6.0}},
                           "intensity": {"pga_g": [0.3]}, "uncertainty": {"samples": 2, "damper_pct": 20.0}},
                          source="two-study.toml")
    rows = run_study(spec, tmp_path, problem=two, client=client, progress=False).rows
    assert (rows["status"] == "ok").all() and len(rows) == 4
    on = rows[rows["controller"] == "passive:4,6"]
    assert on["damper_peak_force_n[low]"].gt(0).all() and on["damper_peak_force_n[mid]"].gt(0).all()
    assert on["damper_peak_voltage_v[mid]"].eq(6.0).all()
    # the two uncertainty samples drew different damper parameters: different forces
    assert on["damper_peak_force_n[low]"].nunique() == 2


def test_figures_drawn_by_the_workers_are_the_clients_and_the_indices_pair_each_case(reference, tmp_path):
    """The reference study drew its figures on the workers: the same PNG bytes as drawing them in
    this process from the stored cases; the J1-J9 columns equal the scalar benchmark_indices of
    each case against its own "without" case (same record, PGA, time scale and sample)."""
    import shutil

    from studio.metrics import benchmark_indices
    from studio.study import write_outputs

    t = reference.timings
    assert t["figures"] == 4 and t["figures_on_workers"] == 4 and t["figures_draw_s"] > 0
    shutil.copytree(reference.out_dir / "cases", tmp_path / "cases")
    local = write_outputs(reference.plan, tmp_path)
    assert local.timings["figures_on_workers"] == 0
    for name in ("box_peak_acc2_cm_s2", "pga_peak_drift_cm"):
        assert local.files[name].read_bytes() == reference.files[name].read_bytes()
    assert (tmp_path / "summary.csv").read_bytes() == reference.files["summary_csv"].read_bytes()
    rows = reference.rows
    without = rows[rows["controller"] == "without"].set_index(["record", "pga_g", "time_scale", "sample"])
    for _, r in rows[rows["controller"] == "passive:4"].iterrows():
        w = without.loc[(r["record"], r["pga_g"], r["time_scale"], r["sample"])]
        expected = benchmark_indices(r.to_dict(), w.to_dict())
        assert {k: r[k] for k in expected} == pytest.approx(expected, rel=0, abs=0, nan_ok=True)
        assert 0 < r["J1"] < 1.5  # a damper changes the base shear by a bounded factor
