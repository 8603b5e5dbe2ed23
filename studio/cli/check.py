"""``studio check``: what the studio makes of a problem file, before anything is designed."""

from __future__ import annotations

import json

from studio.cli.common import add_problem_option


def register(sub) -> None:
    p = sub.add_parser("check", help="check a problem: modes, loop resolution, dampers, sensors, usable controllers")
    add_problem_option(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=cmd_check)


def cmd_check(args) -> int:
    from studio.api import check

    r = check(args.problem)
    if args.json:
        print(json.dumps(r))
        return 0
    st = r["structure"]
    print(f"{r['problem']} ({r['source']}): {st['kind']}, {len(st['levels'])} levels ({', '.join(st['levels'])})")
    print(" mode  frequency (Hz)  damping ratio (%)")
    for i, (f, z) in enumerate(zip(st["frequencies_hz"], st["damping_ratios"])):
        print(f" {i + 1:4d}  {f:14.3f}  {100 * z:17.3f}")
    loop = st["loop"]
    print(f"loop: highest mode {loop['highest_mode_hz']:.4g} Hz (Nyquist {loop['nyquist_hz']:.4g} Hz), "
          f"|lambda| h = {loop['lambda_h']:.3g} (limit {loop['lambda_h_limit']}): {'ok' if loop['ok'] else 'NOT OK'}")
    for d in r["dampers"]:
        where = "-".join(d["between"]) if d["between"] else "by damper_location"
        print(f"damper {d['name']}: {d['model']} between {where}, v_max {d['v_max']:g} V, stroke {d['stroke_m']:g} m, "
              f"force scale {d['force_capacity_n']:.4g} N, at least {d['min_substeps']} RK4 substeps per sample")
    se = r["sensors"]
    print(f"sensors at {se['sample_rate_hz']:g} Hz:")
    for c in se["channels"]:
        filt = f"{c['lowpass_hz']:g} Hz low-pass" if c["lowpass_hz"] else "unfiltered"
        print(f"  {c['name']:<22} {c['measure']:<20} noise {c['noise']:.3g}, {filt}, sampled at {c['sample_rate_hz']:g} Hz")
    for v in se["velocities"]:
        print(f"  {v['name']:<22} velocity of {', '.join(v['dampers'])}")
    print("controllers:")
    for kind, status in r["controllers"].items():
        print(f"  {kind:<16} {status}")
    return 0
