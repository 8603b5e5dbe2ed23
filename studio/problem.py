"""Design problems as data: load and validate a problem file (TOML).

A problem file describes one testbed: the shear building (M, C, K, damper location, ground
influence), the damper model and its parameters, the sensors, the simulation settings, the shaking
table limits and the earthquake cases to run. The paper's testbed ships with the package
(:func:`default_problem_path`); designers keep their own files in ``problems/``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from studio.errors import StudioInputError
from studio.fileio import read_toml
from studio.models.dampers import default_params, parameter_names
from studio.models.sensors import SensorSpec
from studio.models.structure import StructureSpec, validate_structure
from studio.settings import DesignSettings, check_keys, settings_as_table

DAMPER_MODELS = ("modified-bingham", "bingham", "bouc-wen")


@dataclass(frozen=True)
class DamperSpec:
    """Which damper model, its parameters (SI units, volts) and its physical limits."""

    model: str
    params: dict[str, float]
    v_max: float = 8.0
    stroke_m: float = 0.02


@dataclass(frozen=True)
class SimulationSpec:
    """Fixed-step integration: RK4 substeps per sample, and the record time-scale factor (records
    are played ``time_scale`` times faster; 1 plays them as recorded)."""

    substeps: int = 4
    time_scale: float = 1.0


@dataclass(frozen=True)
class Case:
    """One earthquake case: a packaged record name or an AT2 path, scaled to ``pga_g``."""

    record: str
    pga_g: float


@dataclass(frozen=True)
class PassiveSweepSpec:
    """The constant-voltage sweep: one record at several PGAs (g) and voltages (V). Empty fields
    mean: the first case's record, the PGAs of the cases on it, 0 to ``v_max`` in 1 V steps."""

    record: str = ""
    pga_g: tuple[float, ...] = ()
    voltages_v: tuple[float, ...] = ()


@dataclass(frozen=True)
class Problem:
    """A complete design problem, as loaded from a problem file."""

    name: str
    description: str
    structure: StructureSpec
    damper: DamperSpec
    sensors: SensorSpec = field(default_factory=SensorSpec)
    simulation: SimulationSpec = field(default_factory=SimulationSpec)
    shaker: dict[str, float] = field(default_factory=dict)
    cases: tuple[Case, ...] = ()
    passive_sweep: PassiveSweepSpec = field(default_factory=PassiveSweepSpec)
    design: DesignSettings = field(default_factory=DesignSettings)
    truth_damper: DamperSpec | None = None
    source: str = ""

    def fingerprint(self) -> str:
        """A 16-hex-digit hash of everything that decides a simulation or a design: structure,
        damper, sensors, simulation settings and shaker limits (not the name, the description,
        the source path, the cases or the passive sweep)."""
        skip = {"name", "description", "source", "cases", "passive_sweep"}
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in skip}
        text = json.dumps(data, sort_keys=True, default=_canonical)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def damper_params(self, model: str) -> dict[str, float]:
        """Parameters of damper ``model`` for this problem's device: the problem's damper if it is
        that model, else its ``[truth_damper]`` if that is, else the model's defaults with the
        parameters it shares with the problem's damper."""
        if model == self.damper.model:
            return dict(self.damper.params)
        if self.truth_damper is not None and model == self.truth_damper.model:
            return dict(self.truth_damper.params)
        names = parameter_names(model)
        return {**default_params(model), **{k: v for k, v in self.damper.params.items() if k in names}}

    def sweep_plan(self) -> PassiveSweepSpec:
        """The passive sweep with its empty fields filled from the cases and the damper."""
        ps = self.passive_sweep
        record = ps.record or (self.cases[0].record if self.cases else "")
        if not record:
            raise StudioInputError(f"{self.source}: [passive_sweep] needs a 'record' (the problem has no cases)")
        pgas = ps.pga_g or tuple(sorted({c.pga_g for c in self.cases if c.record == record}))
        volts = ps.voltages_v or tuple(float(v) for v in np.arange(0.0, self.damper.v_max + 1e-9, 1.0))
        return PassiveSweepSpec(record, pgas, volts)

    def with_damper(self, model: str | None = None, **params: float) -> "Problem":
        """A copy with another damper model and/or some damper parameters replaced."""
        new_model = model or self.damper.model
        if model is not None and model != self.damper.model:
            merged = self.damper_params(new_model)
        else:
            merged = dict(self.damper.params)
        merged.update({k: float(v) for k, v in params.items()})
        return dataclasses.replace(self, damper=dataclasses.replace(self.damper, model=new_model, params=merged))

    def with_time_scale(self, time_scale: float) -> "Problem":
        if not np.isfinite(time_scale) or time_scale <= 0:
            raise StudioInputError(f"time_scale must be a positive number, got {time_scale!r}")
        return dataclasses.replace(self, simulation=dataclasses.replace(self.simulation, time_scale=float(time_scale)))

    def with_masses_scaled(self, factors) -> "Problem":
        """A copy with each floor mass multiplied by its factor (C unchanged, as identified)."""
        f = np.asarray(factors, dtype=float).reshape(-1)
        s = self.structure
        return dataclasses.replace(self, structure=dataclasses.replace(s, mass=s.mass * np.sqrt(np.outer(f, f))))


def _canonical(x):
    """JSON form of the problem's fields for :meth:`Problem.fingerprint`."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if dataclasses.is_dataclass(x):
        return {f.name: getattr(x, f.name) for f in dataclasses.fields(x)}
    raise TypeError(f"cannot fingerprint {type(x).__name__}")


def default_problem_path() -> Path:
    """The paper's two-story testbed, shipped inside the package."""
    return Path(str(resources.files("studio") / "data" / "problems" / "paper_testbed.toml"))


def default_problem() -> Problem:
    return load_problem(default_problem_path())


def _matrix(table: dict, key: str, where: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    if key not in table:
        raise StudioInputError(f"{where}: missing field '{key}'")
    try:
        value = np.asarray(table[key], dtype=float)
    except (TypeError, ValueError) as exc:
        raise StudioInputError(f"{where}: field '{key}' is not a numeric array ({exc})") from None
    if shape is not None and value.shape != shape:
        raise StudioInputError(f"{where}: field '{key}' has shape {value.shape}, expected {shape}")
    if not np.all(np.isfinite(value)):
        raise StudioInputError(f"{where}: field '{key}' contains NaN or inf")
    return value


def _vector(table: dict, key: str, where: str) -> tuple[float, ...]:
    """A list of finite numbers (a TOML array)."""
    value = _matrix(table, key, where)
    if value.ndim != 1:
        raise StudioInputError(f"{where}: field '{key}' must be a list of numbers, got {table[key]!r}")
    return tuple(float(x) for x in value)


def _number(table: dict, key: str, where: str, default: float | None = None, positive: bool = True) -> float:
    if key not in table:
        if default is None:
            raise StudioInputError(f"{where}: missing field '{key}'")
        return float(default)
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StudioInputError(f"{where}: field '{key}' must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or (positive and value <= 0):
        raise StudioInputError(f"{where}: field '{key}' must be a positive finite number, got {value!r}")
    return value


def load_problem(path: str | Path | None = None) -> Problem:
    """Load and validate a problem file; ``None`` gives the paper's testbed."""
    path = Path(path) if path is not None else default_problem_path()
    return problem_from_dict(read_toml(path, "problem file"), source=str(path))


#: the tables of a problem file and the fields of each (``None``: checked by its own parser)
SCHEMA: dict[str, tuple[str, ...] | None] = {
    "problem": ("name", "description"),
    "structure": ("mass_kg", "damping_n_s_m", "stiffness_n_m", "damper_location", "ground_influence"),
    "damper": None,
    "truth_damper": None,
    "sensors": tuple(f.name for f in dataclasses.fields(SensorSpec)),
    "simulation": tuple(f.name for f in dataclasses.fields(SimulationSpec)),
    "shaker": ("disp_m", "vel_m_s", "acc_m_s2"),
    "cases": ("record", "pga_g"),
    "passive_sweep": tuple(f.name for f in dataclasses.fields(PassiveSweepSpec)),
    "design": None,
}
DAMPER_LIMITS = ("v_max", "stroke_m")


def _table(data: dict, name: str, source: str) -> dict:
    t = data.get(name, {})
    if not isinstance(t, dict):
        raise StudioInputError(f"{source}: [{name}] must be a table, got {t!r}")
    if SCHEMA[name] is not None:
        check_keys(t, SCHEMA[name], f"{source} [{name}]")
    return t


def _damper(dm: dict, where: str, defaults: DamperSpec | None = None) -> DamperSpec:
    """A ``[damper]`` or ``[truth_damper]`` table: ``model``, the model's parameters, limits."""
    model = dm.get("model", defaults.model if defaults else None)
    if model is None:
        raise StudioInputError(f"{where}: missing field 'model'; known models: {', '.join(DAMPER_MODELS)}")
    if model not in DAMPER_MODELS:
        raise StudioInputError(f"{where}: unknown damper model {model!r}; known: {', '.join(DAMPER_MODELS)}")
    names = parameter_names(model)
    check_keys(dm, ("model", *names, *DAMPER_LIMITS), where, f"{model} damper parameter")
    params = dict(default_params(model))
    for key in names:
        if key in dm:
            params[key] = _number(dm, key, where, positive=False)
            if params[key] < 0:
                raise StudioInputError(f"{where}: damper parameter '{key}' must be >= 0, got {params[key]}")
    missing = [k for k in names if k not in params]
    if missing:
        raise StudioInputError(f"{where}: missing damper parameter(s) {', '.join(missing)} of the {model} model")
    v_max = _number(dm, "v_max", where, defaults.v_max if defaults else DamperSpec.v_max)
    stroke = _number(dm, "stroke_m", where, defaults.stroke_m if defaults else DamperSpec.stroke_m)
    return DamperSpec(model, params, v_max, stroke)


def problem_from_dict(data: dict, source: str = "<dict>") -> Problem:
    """Build and validate a :class:`Problem` from the tables of a problem file (see :data:`SCHEMA`)."""
    check_keys(data, SCHEMA, source, "table")
    head = _table(data, "problem", source)
    if "structure" not in data:
        raise StudioInputError(f"{source}: missing table [structure]")
    st = _table(data, "structure", source)
    where = f"{source} [structure]"
    structure = validate_structure(
        _matrix(st, "mass_kg", where),
        _matrix(st, "damping_n_s_m", where),
        _matrix(st, "stiffness_n_m", where),
        _matrix(st, "damper_location", where),
        _matrix(st, "ground_influence", where),
        where,
    )
    if "damper" not in data:
        raise StudioInputError(f"{source}: missing table [damper]")
    damper = _damper(_table(data, "damper", source), f"{source} [damper]")
    truth = None
    if "truth_damper" in data:
        truth = _damper(_table(data, "truth_damper", source), f"{source} [truth_damper]", defaults=damper)

    se = _table(data, "sensors", source)
    where = f"{source} [sensors]"
    d = SensorSpec()
    sensors = SensorSpec(
        _number(se, "sample_rate_hz", where, d.sample_rate_hz),
        _number(se, "lowpass_hz", where, d.lowpass_hz),
        _number(se, "noise_disp_m", where, d.noise_disp_m, positive=False),
        _number(se, "noise_acc_m_s2", where, d.noise_acc_m_s2, positive=False),
    )
    if sensors.lowpass_hz >= sensors.sample_rate_hz / 2:
        raise StudioInputError(f"{where}: lowpass_hz {sensors.lowpass_hz} must be below the Nyquist frequency")

    si = _table(data, "simulation", source)
    where = f"{source} [simulation]"
    d = SimulationSpec()
    substeps = si.get("substeps", d.substeps)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise StudioInputError(f"{where}: field 'substeps' must be a positive integer, got {substeps!r}")
    simulation = SimulationSpec(substeps, _number(si, "time_scale", where, d.time_scale))

    sh = _table(data, "shaker", source)
    shaker = {k: _number(sh, k, f"{source} [shaker]", d) for k, d in (("disp_m", 0.075), ("vel_m_s", 0.838), ("acc_m_s2", 24.5))}

    raw_cases = data.get("cases", [])
    if not isinstance(raw_cases, list):
        raise StudioInputError(f"{source}: 'cases' must be an array of tables [[cases]], got {raw_cases!r}")
    cases = []
    for i, c in enumerate(raw_cases):
        where = f"{source} [[cases]] #{i + 1}"
        if not isinstance(c, dict):
            raise StudioInputError(f"{where}: must be a table with 'record' and 'pga_g', got {c!r}")
        check_keys(c, SCHEMA["cases"], where)
        if "record" not in c:
            raise StudioInputError(f"{where}: missing field 'record'")
        cases.append(Case(str(c["record"]), _number(c, "pga_g", where)))

    ps = _table(data, "passive_sweep", source)
    where = f"{source} [passive_sweep]"
    sweep = PassiveSweepSpec(
        str(ps.get("record", "")),
        _vector(ps, "pga_g", where) if "pga_g" in ps else (),
        _vector(ps, "voltages_v", where) if "voltages_v" in ps else (),
    )
    design = DesignSettings.from_table(data.get("design", {}), source)
    design.nmpc.validate(v_max=damper.v_max, where=f"{source} [design.nmpc]")
    return Problem(
        name=str(head.get("name", Path(source).stem)),
        description=str(head.get("description", "")),
        structure=structure,
        damper=damper,
        sensors=sensors,
        simulation=simulation,
        shaker=shaker,
        cases=tuple(cases),
        passive_sweep=sweep,
        design=design,
        truth_damper=truth,
        source=source,
    )


def _damper_table(d: DamperSpec) -> dict:
    return {"model": d.model, **{k: float(v) for k, v in d.params.items()}, "v_max": d.v_max, "stroke_m": d.stroke_m}


def problem_to_dict(problem: Problem) -> dict:
    """A problem as the nested dict :func:`problem_from_dict` reads back (the tables of its file)."""
    st, se, si, ps = problem.structure, problem.sensors, problem.simulation, problem.passive_sweep
    out = {
        "problem": {"name": problem.name, "description": problem.description},
        "structure": {"mass_kg": st.mass.tolist(), "damping_n_s_m": st.damping.tolist(),
                      "stiffness_n_m": st.stiffness.tolist(), "damper_location": st.damper_location.tolist(),
                      "ground_influence": st.ground_influence.tolist()},
        "damper": _damper_table(problem.damper),
        "sensors": dataclasses.asdict(se),
        "simulation": {"substeps": si.substeps, "time_scale": si.time_scale},
        "shaker": dict(problem.shaker),
        "cases": [{"record": c.record, "pga_g": c.pga_g} for c in problem.cases],
        "passive_sweep": {k: v for k, v in (("record", ps.record), ("pga_g", list(ps.pga_g)),
                                            ("voltages_v", list(ps.voltages_v))) if v},
        "design": {f.name: settings_as_table(getattr(problem.design, f.name))
                   for f in dataclasses.fields(problem.design)},
    }
    if problem.truth_damper is not None:
        out["truth_damper"] = _damper_table(problem.truth_damper)
    return out
