"""Record suites of a tuning: generated Clough-Penzien records, AT2 folders, shipped records.

A suite is a list of cases (record, PGA), each played at the problem's time scale. Its spec is
one line of comma-separated ``key=value`` items (``studio tune lpv --train SPEC``):

``n=40``           generated records (:func:`studio.excitation.suite`), named ``<prefix>-000``...
``seed=1000``      root seed of the generated records (training and validation use different ones)
``pga=0.2/0.3``    intensities (g); generated record ``i`` is played at ``pga[i % len(pga)]``
``at2=DIR``        every ``.AT2`` file of ``DIR``, at every PGA (repeatable)
``records=A/B``    shipped records (``el-centro``, ``northridge``) at every PGA
``cases=problem``  the problem's own ``[[cases]]`` (record and PGA)
``duration=20``    length of the generated records (s, before time scaling)
``prefix=cp``      name prefix of the generated records
``noise=7``        the problem's sensor noise on in the controllers' closed loops, case ``i``
                   drawn with seed ``7 + i`` (the passive cases read no sensor)

The passive frontier of a suite (:func:`passive_frontiers`) is computed once per suite: every
case at constant voltages ``0, 0.5, ..., v_max``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from studio.controllers.passive import Passive
from studio.errors import StudioInputError
from studio.excitation import GroundMotion, load_record, read_at2, suite
from studio.frontier import PassiveFrontier, passive_frontier
from studio.problem import Problem
from studio.simulation.batch import BatchCase, simulate_batch
from studio.simulation.case import prepare_motion

#: the default training and validation suites: 40 generated records each, other seeds;
#: the validation suite adds the shipped records at the problem's case intensities
TRAIN_SPEC = "n=40,seed=1000,pga=0.2/0.3/0.4/0.5"
VALIDATION_SPEC = "n=40,seed=2000,pga=0.2/0.3/0.4/0.5,cases=problem"
SPEC_KEYS = "n, seed, pga, at2, records, cases, duration, prefix, noise"
#: constant voltages of the passive frontier, as fractions of v_max
FRONTIER_STEPS = 16


@dataclass(frozen=True)
class SuiteSpec:
    n: int = 0
    seed: int = 0
    pga_g: tuple[float, ...] = (0.3,)
    at2: tuple[Path, ...] = ()
    records: tuple[str, ...] = ()
    problem_cases: bool = False
    duration_s: float = 20.0
    prefix: str = "cp"
    noise_seed: int | None = None
    text: str = ""


def parse_suite(text: str, where: str = "--train") -> SuiteSpec:
    """A :class:`SuiteSpec` from its one-line spec (see the module docstring)."""
    values: dict = {"at2": [], "records": []}
    for item in (s.strip() for s in str(text).split(",")):
        if not item:
            continue
        key, sep, value = (s.strip() for s in item.partition("="))
        if not sep or not value:
            raise StudioInputError(f"{where}: {item!r} is not key=value (keys: {SPEC_KEYS})")
        try:
            if key == "n":
                values["n"] = int(value)
            elif key == "seed":
                values["seed"] = int(value)
            elif key == "pga":
                values["pga_g"] = tuple(float(v) for v in value.split("/"))
            elif key == "duration":
                values["duration_s"] = float(value)
            elif key == "at2":
                values["at2"].append(Path(value).expanduser())
            elif key == "records":
                values["records"] += value.split("/")
            elif key == "cases":
                if value != "problem":
                    raise StudioInputError(f"{where}: cases={value!r}: the only value is 'problem'")
                values["problem_cases"] = True
            elif key == "prefix":
                values["prefix"] = value
            elif key == "noise":
                values["noise_seed"] = int(value)
            else:
                raise StudioInputError(f"{where}: unknown key {key!r} (keys: {SPEC_KEYS})")
        except StudioInputError:
            raise
        except ValueError:
            raise StudioInputError(f"{where}: {item!r}: the value is not a number") from None
    spec = SuiteSpec(n=values.get("n", 0), seed=values.get("seed", 0), pga_g=values.get("pga_g", (0.3,)),
                     at2=tuple(values["at2"]), records=tuple(values["records"]),
                     problem_cases=values.get("problem_cases", False), duration_s=values.get("duration_s", 20.0),
                     prefix=values.get("prefix", "cp"), noise_seed=values.get("noise_seed"), text=str(text))
    if spec.n < 0 or spec.seed < 0 or (spec.noise_seed is not None and spec.noise_seed < 0):
        raise StudioInputError(f"{where}: n, seed and noise must be >= 0")
    if not spec.pga_g or any(not (np.isfinite(p) and p > 0) for p in spec.pga_g):
        raise StudioInputError(f"{where}: pga must be positive numbers of g, got {list(spec.pga_g)}")
    for folder in spec.at2:
        if not folder.is_dir():
            raise StudioInputError(f"{where}: at2={folder}: folder not found")
    if spec.n == 0 and not spec.at2 and not spec.records and not spec.problem_cases:
        raise StudioInputError(f"{where}: the suite {text!r} has no records (give n=, at2=, records= or cases=problem)")
    return spec


@dataclass
class Suite:
    """The cases of a suite, their table motions (scaled and time-scaled) and their frontiers."""

    spec: SuiteSpec
    records: list[str]
    pga_g: list[float]
    motions: list[GroundMotion]
    fingerprint: str
    frontiers: list[PassiveFrontier] = field(default_factory=list)
    passive: dict = field(default_factory=dict)   # voltage -> list of metric dicts per case

    @property
    def n_cases(self) -> int:
        return len(self.motions)

    def intensities(self) -> list[float]:
        return sorted(set(self.pga_g))

    @property
    def noise_seeds(self) -> list[int | None]:
        """Per case the seed of its sensor noise (``None``: noise-free)."""
        seed = self.spec.noise_seed
        return [None if seed is None else seed + i for i in range(self.n_cases)]

    def controller_cases(self, controller) -> list[BatchCase]:
        """The suite's cases with ``controller`` in the loop (with the suite's sensor noise)."""
        return controller_cases(self.motions, self.noise_seeds, controller)


def controller_cases(motions, noise_seeds, controller) -> list[BatchCase]:
    """One closed loop of ``controller`` per motion, each with its sensor-noise seed."""
    return [BatchCase(m, controller, noise_seed=s) for m, s in zip(motions, noise_seeds, strict=True)]


def build_suite(problem: Problem, spec: SuiteSpec | str, where: str = "--train") -> Suite:
    """Load the records of ``spec``, prepare the case motions and compute the passive frontiers."""
    spec = parse_suite(spec, where) if isinstance(spec, str) else spec
    raw: list[tuple[str, GroundMotion, float]] = []
    if spec.n:
        gen = suite(spec.n, spec.seed, duration_s=spec.duration_s, dt=0.01)
        for i, gm in enumerate(gen):
            raw.append((f"{spec.prefix}{spec.seed}-{i:03d}", gm, spec.pga_g[i % len(spec.pga_g)]))
    for folder in spec.at2:
        files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() == ".at2")
        if not files:
            raise StudioInputError(f"{where}: at2={folder}: no .AT2 files")
        for f in files:
            gm = read_at2(f)
            raw += [(f.stem, gm, pga) for pga in spec.pga_g]
    for name in spec.records:
        gm = load_record(name)
        raw += [(name, gm, pga) for pga in spec.pga_g]
    if spec.problem_cases:
        raw += [(c.record, load_record(c.record), float(c.pga_g)) for c in problem.cases]
    motions = [prepare_motion(problem, gm, pga) for _, gm, pga in raw]
    h = hashlib.sha256(plant_fingerprint(problem).encode())
    for (name, _, pga), m in zip(raw, motions):
        h.update(f"{name}|{pga:.10g}|{m.dt:.12g}".encode())
        h.update(np.ascontiguousarray(m.acc, dtype="<f8").tobytes())
    if spec.noise_seed is not None:
        h.update(f"noise={spec.noise_seed}".encode())
    s = Suite(spec, [r[0] for r in raw], [float(r[2]) for r in raw], motions, h.hexdigest()[:16])
    passive_frontiers(problem, s)
    return s


def plant_fingerprint(problem: Problem) -> str:
    """The problem's fingerprint without its design settings: what decides a simulation."""
    import dataclasses

    from studio.settings import DesignSettings

    return dataclasses.replace(problem, design=DesignSettings()).fingerprint()


def frontier_voltages(problem: Problem) -> list[float]:
    v_max = float(problem.damper.v_max)
    return [v_max * k / FRONTIER_STEPS for k in range(FRONTIER_STEPS + 1)]


def passive_frontiers(problem: Problem, s: Suite) -> None:
    """Every case of ``s`` at the constant voltages of :func:`frontier_voltages` (one batch),
    and per case the frontier of peak 2nd-floor acceleration against peak base drift."""
    volts = frontier_voltages(problem)
    cases = [BatchCase(m, Passive(v)) for v in volts for m in s.motions]
    metrics = simulate_batch(problem, cases)
    n = s.n_cases
    s.passive = {v: metrics[i * n:(i + 1) * n] for i, v in enumerate(volts)}
    s.frontiers = [passive_frontier(volts, [s.passive[v][c]["peak_drift_cm"] for v in volts],
                                    [s.passive[v][c]["peak_acc2_cm_s2"] for v in volts]) for c in range(n)]
