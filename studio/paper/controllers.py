"""The controllers of the paper's Tables I-II, as registry specs, in row order."""

from __future__ import annotations

from pathlib import Path

from studio.controllers.registry import known_kinds
from studio.paper import published as paper

#: controllers of Tables I-II, in row order, as registry specs (lpv gets its design file)
TABLE_CONTROLLERS = ("without", f"passive:{paper.PASSIVE_VOLTAGE_V:g}", "lpv", "lpv_no_aw", "lpv_paper",
                     "lpv_h2", "clipped_optimal", "nmpc_ipopt", "nmpc_rti")


#: left out of ``--quick``: IPOPT at every sample runs in a Python loop (minutes for the four cases)
SLOW_CONTROLLERS = ("nmpc_ipopt",)


def table_controllers(out: Path, quick: bool = False) -> list[str]:
    kinds = set(known_kinds())
    specs = []
    for spec in TABLE_CONTROLLERS:
        kind = spec.split(":")[0]
        if kind not in kinds or (quick and kind in SLOW_CONTROLLERS):
            continue
        if kind in ("lpv", "lpv_no_aw") and (out / "lpv_design.json").exists():
            spec = f"{kind}:{out / 'lpv_design.json'}"
        specs.append(spec)
    return specs
