"""Cases of a study: expansion of a spec, per-case keys and seeds, plant variants.

A case is (record, PGA, time scale, controller, uncertainty sample); a study with a ``[bound]``
table adds one bound case per case and ``drift_of`` controller, labelled ``bound@<controller>``. Its readable ``key`` is
``"record|pga=0.3|ts=4|u=2|passive:4"``; its ``case_id`` is a hash of the key together with
everything that decides its numbers (the studio version, the problem's model, the record's
samples, the drawn plant factors, the noise seed, a controller file's contents), so stored
results are found again by id and a changed input never reuses a stale result.

Seeds never depend on the order of cases or on the worker that runs them:

- the plant of uncertainty sample ``u`` is drawn from seeds hashed from ``(study seed, quantity,
  u)``; every record, intensity and controller sees the same plant for the same ``u``, so
  ratios between controllers are paired;
- sensor noise is seeded from a hash of the case key without the controller, so all
  controllers of a case see the same noise realisation.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import studio
from studio.controllers.base import Controller
from studio.controllers.registry import resolve
from studio.errors import StudioInputError
from studio.excitation import GroundMotion
from studio.problem import Problem, default_problem, load_problem
from studio.study.records import load_records, record_fingerprint
from studio.simulation.variants import PlantVariant, story_stiffnesses
from studio.study.spec import BOUND_PREFIX, StudySpec


def derive_seed(*parts) -> int:
    """A 63-bit seed from a SHA-256 of the parts' text (stable across processes and machines)."""
    text = "\x1f".join(_fmt(p) for p in parts)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little") & (2**63 - 1)


def _fmt(x) -> str:
    if isinstance(x, float):
        return f"{x:.12g}"
    return str(x)


@dataclass(frozen=True)
class StudyCase:
    """One simulation of a study."""

    record: str
    pga_g: float
    time_scale: float
    controller: str       # the label as written in the spec ("passive:4")
    sample: int
    key: str
    case_id: str
    noise_seed: int | None
    variant: PlantVariant = field(default_factory=PlantVariant)


def case_key(record: str, pga_g: float, time_scale: float, sample: int, controller: str) -> str:
    return f"{record}|pga={pga_g:.10g}|ts={time_scale:.10g}|u={sample}|{controller}"


def _uniform(seed: int, n: int, pct: float) -> tuple[float, ...]:
    if pct == 0:
        return (1.0,) * n
    r = np.random.default_rng(seed).uniform(1.0 - pct / 100.0, 1.0 + pct / 100.0, n)
    return tuple(float(x) for x in r)


def draw_variant(spec: StudySpec, problem: Problem, sample: int) -> PlantVariant:
    """The plant factors of uncertainty sample ``sample`` (each quantity on its own seed)."""
    unc = spec.uncertainty
    n = problem.structure.mass.shape[0]
    n_k = n if story_stiffnesses(problem.structure.stiffness) is not None else 1
    if unc.include_nominal and sample == 0:
        return PlantVariant((1.0,) * n, (1.0,) * n_k, tuple((p, 1.0) for p in problem.damper.params))
    mass = _uniform(derive_seed(spec.seed, "mass", sample), n, unc.mass_pct)
    stiff = _uniform(derive_seed(spec.seed, "stiffness", sample), n_k, unc.stiffness_pct)
    damper = []
    for name in problem.damper.params:
        pct = unc.damper_pct.get(name, unc.damper_pct.get("*", 0.0))
        damper.append((name, _uniform(derive_seed(spec.seed, "damper", name, sample), 1, pct)[0]))
    return PlantVariant(mass, stiff, tuple(damper))


# ---- fingerprints --------------------------------------------------------------------------------
def _controller_argument_path(label: str, base_dir: Path) -> tuple[str, Path | None]:
    """``kind:ARG`` with ARG a path relative to the spec file -> the spec to resolve and the path."""
    kind, sep, arg = label.partition(":")
    if not sep or not arg:
        return label, None
    p = Path(arg).expanduser()
    if not p.is_absolute() and (base_dir / p).exists():
        p = base_dir / p
    if p.exists():
        return f"{kind}:{p}", p
    return label, None


def _path_fingerprint(p: Path) -> str:
    h = hashlib.sha256()
    files = [p] if p.is_file() else sorted(q for q in p.rglob("*") if q.is_file())
    for f in files:
        h.update(str(f.relative_to(p) if p.is_dir() else f.name).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


# ---- bound tasks -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class BoundTask:
    """A bound task's recipe: the limit is the peak base drift of the study controller
    ``drift_of`` on the same case; ``objective``, ``substeps`` and ``delta_m_s`` set the solver."""

    drift_of: str
    objective: str = "peak"
    substeps: int = 2
    delta_m_s: float = 1e-3

    @property
    def label(self) -> str:
        return BOUND_PREFIX + self.drift_of


def bound_tasks(spec: StudySpec) -> dict[str, BoundTask]:
    """The spec's bound tasks by row label (empty without a ``[bound]`` table)."""
    if spec.bound is None:
        return {}
    b = spec.bound
    tasks = [BoundTask(c, b.objective, b.substeps, b.delta_mm_s * 1e-3) for c in b.drift_of]
    return {t.label: t for t in tasks}


# ---- the plan -----------------------------------------------------------------------------------
@dataclass
class StudyPlan:
    """A spec made concrete: the problem, the loaded records, the resolved controllers, the cases."""

    spec: StudySpec
    problem: Problem
    records: dict[str, GroundMotion]
    setups: dict[str, Controller]
    controller_specs: dict[str, str]   # label -> the spec resolved (relative paths made absolute)
    cases: list[StudyCase]
    time_scales: tuple[float, ...]
    passive_reference: str | None
    without_reference: str | None
    variants: dict[int, PlantVariant]
    bound_tasks: dict[str, BoundTask] = field(default_factory=dict)

    @property
    def n_cases(self) -> int:
        return len(self.cases)

    @property
    def labels(self) -> list[str]:
        """Row labels in table order: the controllers, then the bound tasks."""
        return list(self.spec.controllers) + list(self.bound_tasks)


def _references(spec: StudySpec, setups: dict[str, Controller]) -> tuple[str | None, str | None]:
    passive = spec.passive_reference
    if passive is None:
        passives = [c for c, s in setups.items() if s.kind == "passive"]
        four = [c for c in passives if getattr(setups[c], "voltage_v", None) == 4.0]
        passive = (four or passives or [None])[0]
    without = spec.without_reference
    if without is None:
        without = next((c for c, s in setups.items() if s.kind == "without"), None)
    return passive, without


def plan_study(spec: StudySpec, problem: Problem | None = None) -> StudyPlan:
    """Load the records, resolve the controllers and expand the cases of ``spec``.

    Parameters
    ----------
    spec : the study
    problem : overrides ``spec.problem`` (default: the spec's problem, else the paper's testbed)
    """
    if problem is None:
        problem = load_problem(spec.problem) if spec.problem is not None else default_problem()
    unc = spec.uncertainty
    for name in unc.damper_pct:
        if name != "*" and name not in problem.damper.params:
            raise StudioInputError(f"{spec.where('uncertainty', 'damper_pct')}.{name}: not a parameter of the "
                                   f"{problem.damper.model} damper ({', '.join(problem.damper.params)})")
    time_scales = spec.time_scales or (problem.simulation.time_scale,)
    records = load_records(spec)

    setups: dict[str, Controller] = {}
    specs: dict[str, str] = {}
    ctrl_fp: dict[str, str] = {}
    for i, label in enumerate(spec.controllers):
        resolvable, path = _controller_argument_path(label, spec.base_dir)
        specs[label] = resolvable
        try:
            setups[label] = resolve(resolvable, problem)
        except StudioInputError as exc:
            raise StudioInputError(f"{spec.where('study', f'controllers[{i}]')} = {label!r}: {exc}") from None
        ctrl_fp[label] = label + ("#" + _path_fingerprint(path) if path is not None else "")
    passive, without = _references(spec, setups)

    pfp = problem.fingerprint()
    rfp = {name: record_fingerprint(gm) for name, gm in records.items()}
    variants = {u: draw_variant(spec, problem, u) for u in range(unc.samples)}
    tasks = bound_tasks(spec)
    for label, task in tasks.items():
        ctrl_fp[label] = json.dumps([label, ctrl_fp[task.drift_of], dataclasses.asdict(task)])
    cases = []
    for rec in records:
        for ts in time_scales:
            for pga in spec.pga_g:
                for u in range(unc.samples):
                    noise_seed = (derive_seed(spec.seed, "noise", case_key(rec, pga, ts, u, ""))
                                  if unc.sensor_noise else None)
                    for label in (*spec.controllers, *tasks):
                        key = case_key(rec, pga, ts, u, label)
                        ident = json.dumps([studio.__version__, key, pfp, rfp[rec], ctrl_fp[label], noise_seed,
                                            dataclasses.asdict(variants[u])])
                        cid = hashlib.sha256(ident.encode()).hexdigest()[:24]
                        cases.append(StudyCase(rec, float(pga), float(ts), label, u, key, cid, noise_seed, variants[u]))
    return StudyPlan(spec, problem, records, setups, specs, cases, tuple(time_scales), passive, without, variants,
                     tasks)
