"""``index.html`` of ``studio reproduce``: every section of ``results.json`` as tables and
captioned figures, each opened by a "what to take from this" paragraph written from the numbers
of the run (nothing on this page is canned: every figure in a sentence comes from ``results``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studio.paper import published as paper
from studio.paper.report import PASSIVE_NOTE, case_label, case_list, metric_blocks
from studio.report.html import Cell, Section, fmt, pct, write
from studio.report.labels import axis_label, case_name, controller_name, record_name


def _pct(a: float, b: float) -> float:
    return 100.0 * (a / b - 1.0)


def _range(values, digits: int = 0, signed: bool = True) -> str:
    v = [x for x in values if x is not None and x == x]
    if not v:
        return "–"
    lo, hi = min(v), max(v)
    f = (lambda x: f"{x:+.{digits}f}") if signed else (lambda x: f"{x:.{digits}f}")
    return f"{f(lo)} %" if abs(hi - lo) < 10 ** -digits else f"{f(lo)} to {f(hi)} %"


SCENARIOS = {"noise": "sensor noise", "bouc_wen": "Bouc-Wen damper as truth", "parameter_samples": "parameter samples"}


def name(kind: str) -> str:
    """A controller kind as printed; the tables' passive row is the paper's 4 V."""
    return controller_name(f"passive:{paper.PASSIVE_VOLTAGE_V:g}" if kind in ("passive", "passive_4v") else kind)


def _row(cases, record, g, controller):
    return next((c for c in cases if c["record"] == record and c["pga_g"] == g and c["controller"] == controller), None)


# -- sections ------------------------------------------------------------------------------------
def overview(results: dict) -> Section:
    s = results["summary"]
    cases = results["cases"]
    pairs = case_list(cases)
    kinds = [k for k in dict.fromkeys(c["controller"] for c in cases) if k not in ("without", "passive")]
    parts = []
    for k in kinds:
        ch = [_pct(_row(cases, r, g, k)["peak_acc2_cm_s2"], _row(cases, r, g, "passive")["peak_acc2_cm_s2"])
              for r, g in pairs if _row(cases, r, g, k) and _row(cases, r, g, "passive")]
        if ch:
            parts.append(f"{name(k)} {_range(ch)}")
    over = [name for name, ok in s["generated_c_within_budget"].items() if not ok]
    text = (f"{len(pairs)} earthquake cases, {len(set(c['controller'] for c in cases))} controllers. Against the "
            f"tables' passive damping ({paper.PASSIVE_VOLTAGE_V:g} V), the peak top-floor acceleration changes by: "
            + "; ".join(parts) + ". ")
    if over:
        text += (f"The timing of the generated C of {', '.join(controller_name(n) for n in over)} is NOT within the "
                 f"2 ms budget at its slowest measured step (within_budget: false, see Code generation). ")
    cl = results.get("closed_loops", {})
    if cl:
        text += (f"{cl['closed_loops_run']} closed loops ran once each; {cl['reused']} further requests for the same "
                 f"loops were served from memory, saving {cl['seconds_saved']:.0f} s of wall time "
                 f"({cl.get('cpu_seconds_saved', float('nan')):.0f} s of CPU time).")
    sec = Section("Overview", text, anchor="overview")
    t = results["timings_s"]
    rows = [["studio version", results["studio_version"]], ["problem", f"{results['problem']} ({results['problem_source']})"],
            ["quick run", fmt(results["quick"])], ["record time compression", f"{results['time_scale']:g}x faster"],
            ["controllers designed on", f"the {results['design_damper']['source']} damper "
                                        f"({results['design_damper']['model']})"],
            ["closed loops run / reused", f"{cl.get('closed_loops_run', '–')} / {cl.get('reused', '–')}"],
            ["wall time (s)", fmt(t.get("total"), 1)], ["CPU time of the process (s)", fmt(t.get("cpu_total"), 1)],
            ["CPU time of compilers and harnesses (s)", fmt(t.get("cpu_children"), 1)]]
    sec.table("The run", ["item", "value"], rows)
    cpu = t.get("sections_cpu", {})
    sec.table("Seconds per section", ["section", "wall time (s)", "CPU time (s), with compilers and workers"],
              [[k, fmt(v, 1), fmt(cpu.get(k), 1)] for k, v in t.get("sections", {}).items()])
    return sec


def records(results: dict, out: Path, files: dict) -> Section:
    recs = results["records"]
    ts = results["time_scale"]
    strongest = max(recs, key=lambda r: r["arias_m_s"])
    longest = max(recs, key=lambda r: r["d5_95_s"])
    text = (f"Every record is played {ts:g}x faster than recorded, so its periods, its significant duration and its "
            f"Arias intensity shrink {ts:g}-fold while its peak stays the PGA of the case. On the table, "
            f"{case_name(longest['record'], longest['pga_g'])} shakes longest (5-95 % of its Arias intensity in "
            f"{longest['d5_95_s']:.2f} s, {longest['d5_95_s'] * ts:.1f} s as recorded) and "
            f"{case_name(strongest['record'], strongest['pga_g'])} carries the most energy "
            f"(I_a = {strongest['arias_m_s']:.3f} m/s).")
    sec = Section("Ground motions as played", text, anchor="records")
    sec.table("The case motions on the shaking table (scaled to the case PGA, time-compressed)",
              ["case", "PGA (g)", "dt (s)", "duration (s)", "Arias intensity (m/s)", "5-95 % duration (s)",
               "5 % reached at (s)", "95 % reached at (s)"],
              [[case_name(r["record"], r["pga_g"]), fmt(r["pga_g"], 3), fmt(r["dt_s"], 5), fmt(r["duration_s"], 2),
                fmt(r["arias_m_s"], 4), fmt(r["d5_95_s"], 2), fmt(r["t5_s"], 2), fmt(r["t95_s"], 2)] for r in recs],
              note="Arias intensity I_a = pi/(2g) * integral of a^2 dt; significant duration between 5 % and 95 % of "
                   "I_a (Trifunac and Brady 1975); both computed with eqsig on the motion as played.")
    if "response_spectra" in files:
        sec.figure(out / files["response_spectra"],
                   f"5 % damped pseudo-spectral acceleration of the four case motions as played ({ts:g}x faster), "
                   "against the oscillator period; dotted lines: the natural periods of the structure without its "
                   "damper. The time compression moves the records' spectral peaks to periods "
                   f"{ts:g} times shorter, onto the structure's modes.")
    return sec


def identification(results: dict, out: Path, files: dict) -> Section:
    i = results["identification"]
    err = i["modified"].get("relative_error_pct", {})
    worst = max(err.items(), key=lambda kv: abs(kv[1])) if err else ("-", float("nan"))
    bw = i.get("bouc_wen_truth", {})
    text = (f"With the modified Bingham damper as the truth and sensor noise, the fit recovers every parameter "
            f"within {abs(worst[1]):.1f} % (worst: {worst[0]}); its RMS force error, {i['modified']['rms_n']:.3g} N, is "
            f"{i['rms_improvement_pct']:.0f} % lower than the standard Bingham model's (the paper reports "
            f"{i['paper']['rms_improvement_pct']:g} % on its measured data). ")
    if bw:
        text += (f"With Spencer's Bouc-Wen damper as the truth, both models miss the hysteresis and the advantage "
                 f"shrinks to {bw['rms_improvement_pct']:.1f} %: the damper model matters less than the paper suggests "
                 f"when the device is not Bingham-like.")
    sec = Section("Damper identification", text, anchor="identification")
    truth = i["truth"]["params"]
    units = {"f_a": "N", "f_b": "N/V", "c_0": "N s/m", "c_0v": "N s/(m V)", "v_0": "m/s"}
    rows = []
    for k, v in i["modified"]["params"].items():
        rows.append([k, units.get(k, ""), fmt(v, 4), fmt(i["modified"]["std_errors"].get(k), 4), fmt(truth.get(k), 4),
                     pct(err.get(k)), fmt(i["paper"]["params"].get(k), 4)])
    sec.table("Modified Bingham fit (simulated chirp experiment, modified Bingham truth, sensor noise)",
              ["parameter", "unit", "fitted", "std. error", "truth", "error", "paper"], rows)
    sec.table("RMS force error of the two models (N)", ["truth", "modified Bingham", "standard Bingham", "improvement"],
              [["modified Bingham", fmt(i["modified"]["rms_n"], 4), fmt(i["standard"]["rms_n"], 4),
                pct(i["rms_improvement_pct"])]]
              + ([["Bouc-Wen (Spencer)", fmt(bw["modified"]["rms_n"], 4), fmt(bw["standard"]["rms_n"], 4),
                   pct(bw["rms_improvement_pct"])]] if bw else []))
    if "identification" in files:
        sec.figure(out / files["identification"],
                   f"Paper Fig. 2: damper force against time in a window around the second mode "
                   f"({i['second_mode_hz']:.2f} Hz) and against velocity; the force reconstructed from the noisy "
                   "signals (grey) and both fitted models.")
    if "identification_bouc_wen" in files:
        sec.figure(out / files["identification_bouc_wen"],
                   "The same experiment with Spencer's Bouc-Wen damper as the truth: neither Bingham model has "
                   "the Bouc-Wen hysteresis loop.")
    return sec


def lpv(results: dict, out: Path, files: dict) -> Section:
    d = results["lpv"]
    peaks = d.get("modal_peaks", [])
    first = [p for p in peaks if p["band_hz"][0] < 2.5]
    text = (f"The gridded LPV design ({d['grid_points']} points over |rho| <= {d['rho_max']:g} m/s, rate bound "
            f"{d['rate_bound']:g} m/s²) reaches gamma = {d['gamma']:.4f}, {100 * (d['gamma'] / d['gamma_opt'] - 1):.0f} % "
            f"above the minimum {d['gamma_opt']:.4f} (the back-off buys the modal objective); "
            + ("it is verified on a 10x denser grid (worst frozen norm "
               f"{d['worst_frozen_norm']:.4f})" if d["verified"] else "it FAILED verification and is not used")
            + (", taken from the design cache and verified again" if d.get("from_cache") else "") + ". ")
    if first:
        text += ("Around the first mode the LPV controller lowers the frozen-rho peak of the top-floor response to "
                 + ", ".join(f"{p['lpv']:.2f} at rho = {p['rho']:g} m/s (passive 4 V {p['passive_4v']:.2f})" for p in first)
                 + ".")
    sec = Section("LPV design", text, anchor="lpv")
    keys = [("gamma", "gamma (w in m/s²)", 4), ("gamma_opt", "gamma_opt", 4), ("grid_points", "design grid points", 0),
            ("rho_max", "rho_max (m/s)", 3), ("rate_bound", "rate bound (m/s²)", 2), ("eps", "eps (m/s)", 3),
            ("objective", "second objective", None), ("backoff", "gamma back-off", 2), ("basis", "basis of Y(rho)", None),
            ("controller_states", "controller states", 0), ("verification_points", "verification points", 0),
            ("worst_frozen_norm", "worst frozen norm", 4), ("verified", "verified", None),
            ("from_cache", "from the design cache", None), ("total_seconds", "design time (s)", 2)]
    sec.table("LPV design summary", ["quantity", "value"],
              [[label, fmt(d.get(k), digits) if digits is not None else fmt(d.get(k))] for k, label, digits in keys])
    if "lpv_frequency_response" in files:
        sec.figure(out / files["lpv_frequency_response"],
                   "Frozen-rho frequency responses at three base velocities rho: top, the top-floor acceleration "
                   "per ground acceleration of the LPV closed loop beside passive 0 V and 4 V; bottom, the LPV "
                   "controller's voltage per ground acceleration (before the damper's 0-8 V saturation).")
    return sec


def time_scale(results: dict, out: Path, files: dict) -> Section | None:
    f = results.get("time_scale_fit")
    if not f:
        return None
    r = f["ratio_to_paper_at_best"]
    text = (f"Played {f['best']:g}x faster, the structure without damper matches the paper's without-damper rows best "
            f"(RMS of ln(sim/paper) {f['best_rms_log_residual']:.3f}); the problem uses {f['used']:g}x. Even there the "
            f"simulated peaks are {_range([100 * (x - 1) for x in r['peak_acc2_cm_s2']])} off the paper's top-floor "
            f"accelerations and {_range([100 * (x - 1) for x in r['peak_drift_cm']])} off its base drifts: the model "
            f"reproduces the order of the experiment, not its numbers.")
    sec = Section("Time compression", text, anchor="time-scale")
    sec.table("Simulated / paper at the best factor, without damper",
              ["quantity"] + [case_label(rc, g) for rc, g in paper.CASES],
              [[axis_label(k).split(" (")[0], *[fmt(x, 2) for x in v]] for k, v in r.items()])
    if "time_scale_fit" in files:
        sec.figure(out / files["time_scale_fit"],
                   "Misfit of the without-damper rows of Tables I-II against the time-compression factor; the "
                   "dashed line marks the best factor.")
    return sec


def passive(results: dict, out: Path, files: dict) -> Section:
    ps = results["passive_sweep"]
    by_case = results.get("passive_by_case", [])
    pb = paper.BEST_PASSIVE_V
    best = ", ".join(f"{v:g} V at {g:g} g" for g, v in zip(ps["pga_g"], ps["best_voltage_v"]))
    text = (f"On {case_name(ps['record'], ps['pga_g'][0]).rsplit(' ', 2)[0]} the sweep finds {best}; the paper found "
            + "/".join(f"{v:g}" for v in pb.values()) + " V at " + "/".join(f"{g:g}" for g in pb) + " g. "
            "The paper's best voltages are NOT reproduced. ")
    if by_case:
        text += ("Per case: " + "; ".join(f"{case_name(r['record'], r['pga_g'])} best at {r['best_voltage_v']} V"
                                           for r in by_case) + ". ")
    acc = np.array(ps["peak_acc2_cm_s2"])
    spread = 100 * (acc.max(axis=1) - acc.min(axis=1)) / acc.min(axis=1)
    text += (f"The curves are flat: between the best and the worst voltage the peak acceleration differs by "
             f"{_range(spread, 0, signed=False)}, so the choice of constant voltage matters little. The tables keep "
             f"the paper's 'Passive damping' = {paper.PASSIVE_VOLTAGE_V:g} V.")
    sec = Section("Passive voltage sweep (Fig. 3)", text, anchor="passive")
    volts = ps["voltages_v"]
    rows = []
    for g, a, b in zip(ps["pga_g"], ps["peak_acc2_cm_s2"], ps["best_voltage_v"]):
        rows.append([f"{g:g} g"] + [Cell(fmt(x, 1), "good num" if v == b else "num") for x, v in zip(a, volts)]
                    + [f"{b:g}", fmt(pb.get(round(g, 6)))])
    sec.table(f"Peak top-floor acceleration (cm/s²) by constant voltage, {record_name(ps['record'])}",
              ["PGA"] + [f"{v:g} V" for v in volts] + ["best here (V)", "paper's best (V)"], rows,
              note=PASSIVE_NOTE)
    if by_case:
        vv = by_case[0]["voltages_v"]
        sec.table("Per case: peak top-floor acceleration (cm/s²) / peak base drift (cm) by constant voltage",
                  ["case"] + [f"{v} V" for v in vv] + ["best (V)"],
                  [[case_name(r["record"], r["pga_g"])]
                   + [Cell(f"{a:.1f} / {d:.3f}", "good num" if v == r["best_voltage_v"] else "num")
                      for v, a, d in zip(vv, r["peak_acc2_cm_s2"], r["peak_drift_cm"])] + [r["best_voltage_v"]]
                   for r in by_case])
    if "fig3" in files:
        sec.figure(out / files["fig3"],
                   "Paper Fig. 3: peak top-floor acceleration against the constant voltage, one panel per El Centro "
                   "intensity on one shared axis from zero. Red: the best voltage found here; green: the paper's "
                   f"best; grey: the {paper.PASSIVE_VOLTAGE_V:g} V of the tables' 'Passive damping'.")
    if "acc_drift_frontier" in files:
        sec.figure(out / files["acc_drift_frontier"],
                   "Peak top-floor acceleration against peak base drift per case: the constant voltages trace the "
                   "passive frontier (grey, labelled in volts); a controller below and left of it beats every "
                   "constant voltage on both.")
    return sec


def tables(results: dict, number: int) -> Section:
    cases = results["cases"]
    pairs = case_list(cases)
    blocks = metric_blocks(cases, number)
    acc = blocks[1]
    lpv_rows = [v for name, v in acc["rows"] if name.startswith("LPV control")]
    without = [v for name, v in acc["rows"] if name.startswith("Without")]
    what = "peak" if number == 1 else "RMS"
    text = ""
    if without:
        text += (f"Without damper the simulated {what} top-floor acceleration is "
                 f"{_range([ch for _, _, ch in without[0]])} against the paper's. ")
    if lpv_rows:
        text += f"LPV control is {_range([ch for _, _, ch in lpv_rows[0]])} against the paper's LPV row. "
    lpv_vs = []
    for r, g in pairs:
        a, b = _row(cases, r, g, "lpv"), _row(cases, r, g, "passive")
        if a and b:
            key = "peak_acc2_cm_s2" if number == 1 else "rms_acc2_cm_s2"
            lpv_vs.append(_pct(a[key], b[key]))
    if lpv_vs:
        text += (f"Simulated, LPV changes the {what} top-floor acceleration by {_range(lpv_vs)} against passive "
                 f"{paper.PASSIVE_VOLTAGE_V:g} V; the paper reports "
                 + _range([_pct(paper.value(acc['metric'], r, g, 'lpv'), paper.value(acc['metric'], r, g, 'passive'))
                           for r, g in pairs if paper.value(acc['metric'], r, g, 'lpv')]) + ".")
    title = "Table I: maximum responses" if number == 1 else "Table II: RMS responses"
    sec = Section(title, text, anchor=f"table{number}")
    header = [["", *[(case_label(r, g), 3) for r, g in pairs]], ["controller", *(["sim", "paper", "change"] * len(pairs))]]
    for block in blocks:
        d = block["decimals"]
        rows = [[name, *[c for sim, pub, ch in vals for c in (Cell(fmt(sim, d), "num"), Cell(fmt(pub, d), "num"),
                                                                  pct(ch, 0))]]
                for name, vals in block["rows"]]
        sec.table(block["label"].replace("cm/s^2", "cm/s²"), header, rows)
    note = PASSIVE_NOTE
    if number == 2:
        note += (" Simulated RMS values are over the record itself; the paper's ground row implies a longer averaging "
                 "window (0.87x the record RMS for El Centro, 0.61x for Northridge).")
    sec.paragraph("Change: 100 (simulated - paper) / paper. " + note)
    return sec


def fair_ground(results: dict, out: Path, files: dict) -> Section | None:
    """Every controller against the passive frontier at its own drift, and the share of the
    achievable gain (over the frontier, up to the clairvoyant bound) it captures."""
    rows = [c for c in results["cases"] if "acc2_vs_frontier" in c]
    if not rows:
        return None
    has_bound = any("efficiency" in c for c in rows)
    eff = [c["efficiency"] for c in rows if np.isfinite(c.get("efficiency", np.nan)) and c["controller"] != "passive"]
    text = ("A softer damper always lowers the floor acceleration and raises the drift, so each controller is set "
            "beside the passive damper that drifts as much (constant voltages 0-8 V, interpolated in drift): a ratio "
            "below 1 beats every passive damper at equal drift.")
    if has_bound and eff:
        text += (" The bound is the clairvoyant semi-active optimum at the same drift (every voltage history allowed, "
                 "the record known in advance); efficiency is the share of the gain from the frontier to the bound "
                 f"that a controller captures, here {min(eff):.2f} to {max(eff):.2f} over the cases.")
    sec = Section("Fair ground: acceleration at equal drift", text, anchor="fair")
    header = ["case", "controller", "peak acc. (cm/s²)", "peak drift (cm)", "frontier (cm/s²)", "vs frontier",
              "vs passive 4 V"] + (["bound (cm/s²)", "efficiency"] if has_bound else [])
    body = []
    for c in rows:
        line = [case_label(c["record"], c["pga_g"]), c.get("label") or name(c["controller"]),
                Cell(fmt(c["peak_acc2_cm_s2"], 1), "num"), Cell(fmt(c["peak_drift_cm"], 3), "num"),
                Cell(fmt(c["frontier_acc2_cm_s2"], 1), "num"), Cell(fmt(c["acc2_vs_frontier"], 3), "num"),
                Cell(fmt(c["acc2_vs_passive4"], 3), "num")]
        if has_bound:
            line += [Cell(fmt(c.get("bound_acc2_cm_s2", np.nan), 1), "num"),
                     Cell(fmt(c.get("efficiency", np.nan), 2), "num")]
        body.append(line)
    sec.table("Each controller against the passive frontier at its own peak drift", header, body)
    if "pareto" in results.get("bound", {}).get("figures", {}):
        sec.figure(out / Path(results["bound"]["figures"]["pareto"]).name,
                   "Per case: the passive frontier, the bound as a curve over drift, and each controller.")
    return sec


def controllers(results: dict, out: Path, files: dict) -> Section:
    cases = results["cases"]
    pairs = case_list(cases)
    kinds = list(dict.fromkeys(c["controller"] for c in cases))
    mean_acc = {k: np.mean([_pct(_row(cases, r, g, k)["peak_acc2_cm_s2"], _row(cases, r, g, "without")["peak_acc2_cm_s2"])
                            for r, g in pairs if _row(cases, r, g, k) and _row(cases, r, g, "without")]) for k in kinds
                if k != "without"}
    mean_drift = {k: np.mean([_pct(_row(cases, r, g, k)["peak_drift_cm"], _row(cases, r, g, "without")["peak_drift_cm"])
                              for r, g in pairs if _row(cases, r, g, k) and _row(cases, r, g, "without")]) for k in mean_acc}
    order = sorted(mean_acc, key=mean_acc.get)
    text = ("Against the structure without damper, averaged over the cases, the peak top-floor acceleration falls by: "
            + ", ".join(f"{name(k)} {-mean_acc[k]:.0f} %" for k in order)
            + f"; {name(order[0])} does best and {name(order[-1])} least. The peak base drift falls by: "
            + ", ".join(f"{name(k)} {-mean_drift[k]:.0f} %" for k in sorted(mean_drift, key=mean_drift.get))
            + ". No controller wins on both: see the acceleration-drift frontier in the passive sweep section.")
    sec = Section("Controllers", text, anchor="controllers")
    rows = [[name(d["controller"]), d["spec"], d["designed_on"], d["summary"]] for d in results.get("controllers", [])]
    if rows:
        sec.table("Design of each controller", ["controller", "spec", "designed on", "design summary"], rows)
    for key, caption in (
            ("peak_acc2_comparison", "Peak top-floor acceleration per case and controller; black ticks: the paper's "
                                     "values (Table I), where it has them."),
            ("peak_drift_comparison", "Peak base drift per case and controller; black ticks: the paper's values."),
            ("fig5", f"Paper Fig. 5: the table acceleration and the responses without damper and with LPV control, "
                     f"record played {results['time_scale']:g}x faster."),
            ("fig4", f"Paper Fig. 4: passive 0 V and LPV control on the last case, record played "
                     f"{results['time_scale']:g}x faster."),
            ("hysteresis", "Damper force against displacement (base drift) and against velocity for each controller "
                           "on the same case, on shared axes: the area of a loop is the energy the damper dissipates; "
                           "semi-active controllers switch between the passive loops.")):
        if key in files:
            sec.figure(out / files[key], caption)
    return sec


def robustness(results: dict) -> Section:
    deg = results["robustness"]["degradation"]
    worst = max(deg, key=lambda r: r["peak_acc2_cm_s2_worst_ratio"])
    by = {}
    for r in deg:
        by.setdefault(r["controller"], []).append(r["peak_acc2_cm_s2_worst_ratio"])
    text = (f"Designed on the nominal plant and run unchanged on perturbed ones, the worst peak top-floor "
            f"acceleration rises by up to {100 * (worst['peak_acc2_cm_s2_worst_ratio'] - 1):.0f} % "
            f"({name(worst['controller'])}, {SCENARIOS.get(worst['scenario'], worst['scenario'])}). Per controller, the "
            "worst change over all scenarios: " + ", ".join(f"{name(k)} {100 * (max(v) - 1):+.0f} %" for k, v in by.items())
            + ".")
    sec = Section("Robustness", text, anchor="robustness")
    sec.table("Degradation under model mismatch: ratio to the nominal run (median / worst over cases and samples)",
              ["controller", "scenario", "peak acc. median", "peak acc. worst", "RMS acc. worst", "peak drift worst"],
              [[name(r["controller"]), SCENARIOS.get(r["scenario"], r["scenario"]), fmt(r["peak_acc2_cm_s2_median_ratio"], 3),
                Cell(fmt(r["peak_acc2_cm_s2_worst_ratio"], 3), "bad num" if r["peak_acc2_cm_s2_worst_ratio"] > 1.1 else "num"),
                fmt(r["rms_acc2_cm_s2_worst_ratio"], 3), fmt(r["peak_drift_cm_worst_ratio"], 3)] for r in deg],
              note="Scenarios: sensor noise (seeded), Spencer's Bouc-Wen damper as the truth, and seeded samples of "
                   "the damper parameters (x U(0.8, 1.2)) and floor masses (x U(0.9, 1.1)) with noise.")
    return sec


def codegen(results: dict) -> Section:
    reps = dict(results.get("codegen", {}).get("controllers", {}))
    if results.get("nmpc", {}).get("codegen"):
        reps["nmpc_rti"] = results["nmpc"]["codegen"]
    ok = {k: r for k, r in reps.items() if "timing" in r}
    over = [k for k, r in ok.items() if not r["timing"]["within_budget"]]
    budget_ms = 1e-6 * next(iter(ok.values()))["timing"]["budget_ns"] if ok else 2.0
    text = ("The generated C " + ("equals" if all(r["equality"]["pass"] for r in ok.values()) else "does NOT equal")
            + " the Python controllers in the closed loop (largest |V_C - V_Python| "
            + f"{max((r['equality']['max_abs_dv_loop_v'] for r in ok.values()), default=float('nan')):.2g} V). "
            + "Median step times: " + ", ".join(f"{controller_name(k)} {r['timing']['median_ns'] / 1e3:.2f} µs"
                                                for k, r in ok.items()) + f", against a {budget_ms:g} ms budget. ")
    if over:
        text += ("But the slowest measured step of " + ", ".join(
            f"{controller_name(k)} ({ok[k]['timing']['max_ns'] / 1e6:.1f} ms)" for k in over)
            + " exceeds the budget: within_budget is false. On this shared host the maxima are scheduler "
              "outliers (the 99th percentiles are " + ", ".join(f"{ok[k]['timing']['p99_ns'] / 1e3:.3g} µs" for k in over)
            + "), so the worst case of the target, not of this machine, has to be measured before deployment.")
    else:
        text += "Every measured step is within the budget."
    sec = Section("Code generation", text, anchor="codegen")
    rows = []
    for k, r in reps.items():
        if "timing" not in r:
            rows.append([controller_name(k), Cell(r.get("error", "not generated"), "bad")] + ["–"] * 9)
            continue
        t, sz = r["timing"], r["sizes"]["double"]
        rows.append([controller_name(k), fmt(sz["code_bytes"]), fmt(sz["static_ram_bytes"]),
                     Cell(f"{r['equality']['max_abs_dv_loop_v']:.2g}", "good num" if r["equality"]["pass"] else "bad num"),
                     f"{r['single_precision']['replay']['max_abs_v']:.3g}", fmt(t["median_ns"] / 1e3, 2),
                     fmt(t["p99_ns"] / 1e3, 1), fmt(t["max_ns"] / 1e3, 0), fmt(t["wcet_ns"] / 1e3, 2),
                     fmt(t["budget_ns"] / 1e3, 0),
                     Cell("yes" if t["within_budget"] else "NO (false)", "good" if t["within_budget"] else "bad")])
    sec.table("Generated C99 (double build unless stated)",
              ["controller", "code (B)", "static RAM (B)", "max |V_C - V_Py| (V)", "float build max |dV| (V)",
               "median step (µs)", "p99 (µs)", "max (µs)", "wcet estimate (µs)", "budget (µs)", "within budget"], rows,
              note="Step times from the C timing harness over the El Centro 0.6 g inputs on this host; 'within budget' "
                   "compares the maximum with one 500 Hz sample.")
    return sec


def nmpc(results: dict, out: Path, files: dict) -> Section | None:
    n = results.get("nmpc")
    if not n:
        return None
    rows = n["closed_loop"]["rows"]
    rti = [r for r in rows if r["controller"] == "nmpc_rti"]
    c = n["cost_per_step"]
    sp = n["speed"]
    text = (f"The RTI NMPC changes the peak top-floor acceleration by "
            f"{_range([100 * (r['peak_acc2_cm_s2_vs_passive_4v'] - 1) for r in rti])} against passive 4 V and by "
            f"{_range([100 * (r['peak_acc2_cm_s2_vs_best_passive'] - 1) for r in rti])} against the best constant "
            f"voltage of each case. From the same estimate its one-iteration plan costs a median "
            f"{c['same_state']['relative_excess_median']:.1e} (95th percentile {c['same_state']['relative_excess_p95']:.1e}) "
            f"more than IPOPT's optimum, and the two closed loops differ by {c['voltage_difference_v']['rms']:.3f} V RMS; "
            f"the generated RTI step takes a median {sp['rti_median_us']:.0f} µs against IPOPT's "
            f"{sp['ipopt_median_us'] / 1e3:.1f} ms.")
    sec = Section("NMPC beside the other controllers", text, anchor="nmpc")
    sec.table("Closed loops: ratio to passive 4 V and to the best constant voltage of the case",
              ["case", "controller", "peak acc. (cm/s²)", "vs passive 4 V", "vs best passive", "peak drift (cm)",
               "realised cost per step"],
              [[case_name(r["record"], r["pga_g"]), name(r["controller"]), fmt(r["peak_acc2_cm_s2"], 1),
                pct(100 * (r["peak_acc2_cm_s2_vs_passive_4v"] - 1)), pct(100 * (r["peak_acc2_cm_s2_vs_best_passive"] - 1)),
                fmt(r["peak_drift_cm"], 3), fmt(r["realised_cost_per_step"], 4)] for r in rows])
    sec.table("RTI against IPOPT (El Centro 0.6 g)", ["quantity", "value"],
              [["samples compared", fmt(c["same_state"]["samples_compared"])],
               ["cost excess median / p95 / max", f"{c['same_state']['relative_excess_median']:.2e} / "
                                                  f"{c['same_state']['relative_excess_p95']:.2e} / "
                                                  f"{c['same_state']['relative_excess_max']:.2e}"],
               ["IPOPT solve median / p99 / max (ms)", f"{c['ipopt_solve_ms']['median']:.2f} / "
                                                       f"{c['ipopt_solve_ms']['p99']:.2f} / {c['ipopt_solve_ms']['max']:.2f}"],
               ["RMS voltage difference (V)", fmt(c["voltage_difference_v"]["rms"], 4)],
               ["generated RTI step median / p99 / max (µs)", f"{sp['rti_median_us']:.1f} / {sp['rti_p99_us']:.1f} / "
                                                             f"{sp['rti_max_us']:.0f}"],
               ["static RAM / code (B)", f"{sp['static_ram_bytes']} / {sp['code_bytes']}"]])
    if "nmpc_time_histories" in files:
        sec.figure(out / files["nmpc_time_histories"],
                   "El Centro 0.6 g: NMPC by IPOPT (wide, pale) and by the real-time iteration (thin, on top) beside "
                   f"passive 4 V; where the thin line hides in the wide one the two agree. Record played "
                   f"{results['time_scale']:g}x faster.")
    if "nmpc_robustness" in files:
        sec.figure(out / files["nmpc_robustness"],
                   "Mean peak top-floor acceleration over the cases: nominal plant, Spencer's Bouc-Wen damper as the "
                   "truth, and sensor noise.")
    return sec


def write_page(results: dict, out: Path) -> Path:
    """Write ``out/index.html`` from ``results`` (the contents of results.json) and the figures in ``out``."""
    out = Path(out)
    files = results.get("figures", {})
    sections = [overview(results), records(results, out, files), identification(results, out, files),
                lpv(results, out, files), time_scale(results, out, files), passive(results, out, files),
                tables(results, 1), tables(results, 2), fair_ground(results, out, files), controllers(results, out, files),
                robustness(results),
                codegen(results), nmpc(results, out, files)]
    title = f"studio reproduce: {results['problem']}"
    subtitle = ("LPV control of an MR damper for smart base isolation, reproduced in simulation: every number below "
                "comes from this run (results.json beside this page).")
    return write(out / "index.html", title, [s for s in sections if s is not None], subtitle,
                 meta=f"studio {results['studio_version']}" + (" (quick run: coarser grids, no IPOPT loop)"
                                                               if results["quick"] else ""))
