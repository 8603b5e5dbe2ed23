"""Design problems as data: load and validate a problem file (TOML).

A problem file describes one testbed: the shear building (M, C, K, or storey masses and
stiffnesses with Rayleigh or modal damping; fixed-base or base-isolated), its dampers (each a
model with its parameters in SI or in a stated unit system, its limits, and the levels it
connects), the sensors (which channels are measured, with noise, filter and sample rate), the
simulation settings, the shaking table limits, the earthquake cases to run and what
``studio reproduce`` runs. The paper's testbed ships with the package
(:func:`default_problem_path`), and so does Dyke et al. (1996)'s three-storey frame
(:func:`shipped_problem_path`); designers keep their own files in ``problems/``.
The schema is in ``docs/architecture.md`` and ``docs/problems.md``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from studio.errors import StudioInputError
from studio.fileio import read_toml
from studio.models.dampers import default_params, parameter_names, to_si
from studio.models.sensors import QUANTITIES, ChannelSpec, SensorSpec, resolve_layout
from studio.models.structure import (STRUCTURE_KINDS, StructureSpec, chain_stiffness, check_loop_resolution,
                                     damper_column, level_names, modal_damping, rayleigh_damping,
                                     validate_structure)
from studio.settings import DesignSettings, check_keys, settings_as_table, unknown_key_message

DAMPER_MODELS = ("modified-bingham", "bingham", "bouc-wen")
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class DamperSpec:
    """One damper: its model and parameters (SI units, volts), its physical limits, its name and
    the levels it connects (``(i, j)``, 0 the ground; ``None`` when given only by its column of
    ``[structure] damper_location``)."""

    model: str
    params: dict[str, float]
    v_max: float = 8.0
    stroke_m: float = 0.02
    name: str = "damper"
    between: tuple[int, int] | None = None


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


#: the sections ``studio reproduce`` can run, in data-flow order
REPRODUCE_SECTIONS = ("identification", "lpv", "time_scale_fit", "passive_sweep", "cases", "robustness", "codegen",
                      "nmpc", "bound")


@dataclass(frozen=True)
class PublishedRow:
    """Numbers from the literature for one case and controller (``label``), metric name ->
    value or per-floor / per-damper list, in the units of the metric's name."""

    label: str
    record: str
    pga_g: float
    values: dict


@dataclass(frozen=True)
class ReproduceSpec:
    """What ``studio reproduce`` runs for this problem (the ``[reproduce]`` table).

    ``controllers``: ``(label, spec)`` pairs, the rows of the tables (empty: the paper's);
    ``sections``: :data:`REPRODUCE_SECTIONS` to run (empty: all); ``design_damper``:
    ``"identified"`` or ``"nominal"`` (empty: identified when the identification runs);
    ``published``: the reference numbers the tables are set beside; ``source``: where they
    come from.
    """

    controllers: tuple[tuple[str, str], ...] = ()
    sections: tuple[str, ...] = ()
    design_damper: str = ""
    published: tuple[PublishedRow, ...] = ()
    source: str = ""


@dataclass(frozen=True)
class Problem:
    """A complete design problem, as loaded from a problem file."""

    name: str
    description: str
    structure: StructureSpec
    dampers: tuple[DamperSpec, ...]
    sensors: SensorSpec = field(default_factory=SensorSpec)
    simulation: SimulationSpec = field(default_factory=SimulationSpec)
    shaker: dict[str, float] = field(default_factory=dict)
    cases: tuple[Case, ...] = ()
    passive_sweep: PassiveSweepSpec = field(default_factory=PassiveSweepSpec)
    design: DesignSettings = field(default_factory=DesignSettings)
    truth_damper: DamperSpec | None = None
    source: str = ""
    reproduce: ReproduceSpec = field(default_factory=ReproduceSpec)

    @property
    def damper(self) -> DamperSpec:
        """The first (for most problems the only) damper."""
        return self.dampers[0]

    @property
    def n_dampers(self) -> int:
        return len(self.dampers)

    @property
    def v_max(self) -> np.ndarray:
        """Every damper's largest voltage (V), in damper order."""
        return np.array([d.v_max for d in self.dampers], dtype=float)

    def single_damper(self, what: str) -> DamperSpec:
        """The damper of a one-damper problem; a clear error naming ``what`` otherwise."""
        if self.n_dampers != 1:
            raise StudioInputError(f"{self.source or 'problem'}: {what} handles one damper; the problem has "
                                   f"{self.n_dampers} ({', '.join(d.name for d in self.dampers)})")
        return self.dampers[0]

    def lpv_inputs(self, who: str = "lpv", displacement: bool = False) -> tuple[str, ...]:
        """The names of an LPV controller's measurements: the absolute acceleration of the top
        level and the velocity of the (one) damper, and with ``displacement`` (a design that
        reads it: ``drift_gain``, or ``lpv_h2``) the damper's displacement; a clear error naming
        ``who`` when the problem has several dampers or lacks a channel."""
        damper = self.single_damper(f"the LPV controller {who!r}")
        top = self.structure.n_dof - 1
        acc = self.sensors.channel("acceleration", top)
        vel = self.sensors.velocity_of(0)
        missing = []
        if acc is None:
            missing.append(f"the absolute acceleration of the top level {self.structure.levels[top]!r} (a channel "
                           f"measure = \"acceleration\", at = \"{self.structure.levels[top]}\")")
        if vel is None:
            missing.append(f"the velocity of damper {damper.name!r} (a displacement channel at each end it does not "
                           "share with the ground, or a damper-displacement channel)")
        disp = None
        if displacement:
            i, j = damper.between if damper.between is not None else (None, None)
            disp = self.sensors.channel("damper-displacement", 0) or (
                self.sensors.channel("displacement", j - 1) if i == 0 else None)
            if disp is None:
                missing.append(f"the displacement of damper {damper.name!r} (its design reads it: drift_gain; a "
                               "damper-displacement channel, or a displacement channel where it meets the ground)")
        if missing:
            raise StudioInputError(f"{self.source or 'problem'} [sensors]: controller {who!r} needs "
                                   + " and ".join(missing))
        return (acc, vel) + ((disp,) if displacement else ())

    def fingerprint(self) -> str:
        """A 16-hex-digit hash of everything that decides a simulation or a design: structure,
        dampers, sensors, simulation settings and shaker limits (not the name, the description,
        the source path, the cases, the passive sweep or the reproduce table)."""
        skip = {"name", "description", "source", "cases", "passive_sweep", "reproduce"}
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in skip}
        text = json.dumps(data, sort_keys=True, default=_canonical)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def damper_params(self, model: str, index: int = 0) -> dict[str, float]:
        """Parameters of damper ``model`` for damper ``index``'s device: that damper's if it is
        that model, else the ``[truth_damper]`` if that is, else the model's defaults with the
        parameters it shares with the damper."""
        damper = self.dampers[index]
        if model == damper.model:
            return dict(damper.params)
        if self.truth_damper is not None and model == self.truth_damper.model:
            return dict(self.truth_damper.params)
        names = parameter_names(model)
        return {**default_params(model), **{k: v for k, v in damper.params.items() if k in names}}

    def sweep_plan(self) -> PassiveSweepSpec:
        """The passive sweep with its empty fields filled from the cases and the damper."""
        ps = self.passive_sweep
        record = ps.record or (self.cases[0].record if self.cases else "")
        if not record:
            raise StudioInputError(f"{self.source}: [passive_sweep] needs a 'record' (the problem has no cases)")
        pgas = ps.pga_g or tuple(sorted({c.pga_g for c in self.cases if c.record == record}))
        volts = ps.voltages_v or tuple(float(v) for v in np.arange(0.0, self.damper.v_max + 1e-9, 1.0))
        return PassiveSweepSpec(record, pgas, volts)

    def with_damper(self, model: str | None = None, index: int | None = None, **params: float) -> "Problem":
        """A copy with another damper model and/or some damper parameters replaced, for damper
        ``index`` (default: every damper)."""
        which = range(self.n_dampers) if index is None else [index]
        dampers = list(self.dampers)
        for j in which:
            d = dampers[j]
            new_model = model or d.model
            merged = self.damper_params(new_model, j) if new_model != d.model else dict(d.params)
            merged.update({k: float(v) for k, v in params.items()})
            dampers[j] = dataclasses.replace(d, model=new_model, params=merged)
        return dataclasses.replace(self, dampers=tuple(dampers))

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


def shipped_problem_path(name: str) -> Path:
    """A problem file shipped with the package: ``paper_testbed`` or ``dyke1996_three_story``."""
    path = Path(str(resources.files("studio") / "data" / "problems" / f"{name}.toml"))
    if not path.is_file():
        known = sorted(p.stem for p in path.parent.glob("*.toml"))
        raise StudioInputError(f"no shipped problem {name!r}; known: {', '.join(known)}")
    return path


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
    "structure": ("kind", "mass_kg", "damping_n_s_m", "stiffness_n_m", "damper_location", "ground_influence",
                  "floor_masses_kg", "story_stiffnesses_n_m", "damping", "damping_ratio", "damping_ratios",
                  "rayleigh_modes"),
    "damper": None,
    "dampers": None,
    "truth_damper": None,
    "sensors": ("sample_rate_hz", "lowpass_hz", "noise_disp_m", "noise_acc_m_s2", "noise_force_n", "channels"),
    "simulation": tuple(f.name for f in dataclasses.fields(SimulationSpec)),
    "shaker": ("disp_m", "vel_m_s", "acc_m_s2"),
    "cases": ("record", "pga_g"),
    "passive_sweep": tuple(f.name for f in dataclasses.fields(PassiveSweepSpec)),
    "design": None,
    "reproduce": ("controllers", "sections", "design_damper", "published", "source"),
}
DAMPER_KEYS = ("model", "v_max", "stroke_m", "name", "between", "units")
CHANNEL_KEYS = ("measure", "at", "damper", "noise", "lowpass_hz", "sample_rate_hz")
DAMPING_MODELS = ("rayleigh", "modal")


def _table(data: dict, name: str, source: str) -> dict:
    t = data.get(name, {})
    if not isinstance(t, dict):
        raise StudioInputError(f"{source}: [{name}] must be a table, got {t!r}")
    if SCHEMA[name] is not None:
        check_keys(t, SCHEMA[name], f"{source} [{name}]")
    return t


def _tables(data: dict, name: str, source: str) -> list[dict]:
    items = data.get(name, [])
    if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
        raise StudioInputError(f"{source}: '{name}' must be an array of tables [[{name}]], got {items!r}")
    return items


def _exactly_one(st: dict, keys: tuple[str, str], where: str) -> str:
    given = [k for k in keys if k in st]
    if not given:
        raise StudioInputError(f"{where}: missing field '{keys[0]}' (or '{keys[1]}')")
    if len(given) > 1:
        raise StudioInputError(f"{where}: give one of the fields '{keys[0]}' and '{keys[1]}', not both")
    return given[0]


def _structure(st: dict, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]:
    """M, C, K, Lambda and the kind from a [structure] table: matrices, or storey masses and
    stiffnesses; the damping as a matrix, or Rayleigh or modal damping ratios."""
    kind = st.get("kind", "base-isolated")
    if kind not in STRUCTURE_KINDS:
        raise StudioInputError(f"{where}: field 'kind' is {kind!r}; known: {', '.join(STRUCTURE_KINDS)}")
    if _exactly_one(st, ("mass_kg", "floor_masses_kg"), where) == "mass_kg":
        M = _matrix(st, "mass_kg", where)
    else:
        m = _matrix(st, "floor_masses_kg", where)
        if m.ndim != 1 or m.size < 1 or np.any(m <= 0):
            raise StudioInputError(f"{where}: field 'floor_masses_kg' must be a list of positive masses, got {m.tolist()}")
        M = np.diag(m)
    n = M.shape[0] if M.ndim == 2 else 0
    if _exactly_one(st, ("stiffness_n_m", "story_stiffnesses_n_m"), where) == "stiffness_n_m":
        K = _matrix(st, "stiffness_n_m", where)
    else:
        k = _matrix(st, "story_stiffnesses_n_m", where)
        if k.ndim != 1 or k.size != n or np.any(k <= 0):
            raise StudioInputError(f"{where}: field 'story_stiffnesses_n_m' must be {n} positive stiffnesses "
                                   f"(one per level, bottom up), got {k.tolist()}")
        K = chain_stiffness(k)
    if _exactly_one(st, ("damping_n_s_m", "damping"), where) == "damping_n_s_m":
        for key in ("damping_ratio", "damping_ratios", "rayleigh_modes"):
            if key in st:
                raise StudioInputError(f"{where}: field '{key}' needs damping = \"rayleigh\" or \"modal\" in place "
                                       "of damping_n_s_m")
        C = _matrix(st, "damping_n_s_m", where)
    else:
        C = _damping_model(st, M, K, where)
    lam = _matrix(st, "ground_influence", where) if "ground_influence" in st else np.ones(n)
    return M, C, K, lam, kind


def _damping_model(st: dict, M: np.ndarray, K: np.ndarray, where: str) -> np.ndarray:
    model = st["damping"]
    if model not in DAMPING_MODELS:
        raise StudioInputError(f"{where}: field 'damping' is {model!r}; known: {', '.join(DAMPING_MODELS)} "
                               "(or give the matrix damping_n_s_m)")
    if M.shape != K.shape or M.ndim != 2:
        raise StudioInputError(f"{where}: mass and stiffness must be square matrices of one size")
    n = M.shape[0]
    if model == "rayleigh":
        if "damping_ratios" in st:
            raise StudioInputError(f"{where}: Rayleigh damping takes one 'damping_ratio' at its two 'rayleigh_modes'")
        zeta = _number(st, "damping_ratio", where)
        modes = tuple(int(m) for m in st.get("rayleigh_modes", [1, 2]))
        if n < 2:
            raise StudioInputError(f"{where}: Rayleigh damping needs two modes; use damping = \"modal\" for one DOF")
        if len(modes) != 2 or not all(1 <= m <= n for m in modes) or modes[0] == modes[1]:
            raise StudioInputError(f"{where}: field 'rayleigh_modes' must be two different mode numbers in 1..{n}, "
                                   f"got {list(modes)}")
        return rayleigh_damping(M, K, zeta, (modes[0] - 1, modes[1] - 1))
    if "rayleigh_modes" in st:
        raise StudioInputError(f"{where}: field 'rayleigh_modes' is for damping = \"rayleigh\"")
    if _exactly_one(st, ("damping_ratio", "damping_ratios"), where) == "damping_ratio":
        ratios = _number(st, "damping_ratio", where)
    else:
        ratios = _matrix(st, "damping_ratios", where)
        if ratios.shape != (n,):
            raise StudioInputError(f"{where}: field 'damping_ratios' must have one ratio per mode ({n})")
    return modal_damping(M, K, ratios)


def _level(value, levels: tuple[str, ...], where: str, key: str) -> int:
    """A level number (0 the ground, i the i-th DOF from the bottom) from a number or a name."""
    names = ("ground",) + levels
    if isinstance(value, str):
        if value not in names:
            raise StudioInputError(f"{where}: field '{key}' names level {value!r}; known: {', '.join(names)}")
        return names.index(value)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= len(levels):
        raise StudioInputError(f"{where}: field '{key}' must be a level number 0..{len(levels)} (0 the ground) or "
                               f"one of {', '.join(names)}, got {value!r}")
    return value


def between_from_column(column: np.ndarray) -> tuple[int, int] | None:
    """The levels ``(i, i + 1)`` a ``Gamma`` column connects, or ``None`` if it is no such column."""
    n = column.size
    for j in range(1, n + 1):
        if np.array_equal(column, damper_column((j - 1, j), n)):
            return (j - 1, j)
    return None


def _damper(dm: dict, where: str, defaults: DamperSpec | None = None, levels: tuple[str, ...] = ()) -> DamperSpec:
    """A ``[damper]``, ``[[dampers]]`` or ``[truth_damper]`` table: ``model``, the model's
    parameters in ``units`` (default SI), limits, name, the levels it connects."""
    model = dm.get("model", defaults.model if defaults else None)
    if model is None:
        raise StudioInputError(f"{where}: missing field 'model'; known models: {', '.join(DAMPER_MODELS)}")
    if model not in DAMPER_MODELS:
        raise StudioInputError(f"{where}: unknown damper model {model!r}; known: {', '.join(DAMPER_MODELS)}")
    names = parameter_names(model)
    check_keys(dm, (*names, *DAMPER_KEYS), where, f"{model} damper parameter")
    given = {}
    for key in names:
        if key in dm:
            given[key] = _number(dm, key, where, positive=False)
            if given[key] < 0:
                raise StudioInputError(f"{where}: damper parameter '{key}' must be >= 0, got {given[key]}")
    units = dm.get("units", "SI")
    params = {**default_params(model), **to_si(model, given, units, where)}
    missing = [k for k in names if k not in params]
    if missing:
        raise StudioInputError(f"{where}: missing damper parameter(s) {', '.join(missing)} of the {model} model")
    params = {k: params[k] for k in names}
    v_max = _number(dm, "v_max", where, defaults.v_max if defaults else DamperSpec.v_max)
    stroke = _number(dm, "stroke_m", where, defaults.stroke_m if defaults else DamperSpec.stroke_m)
    name = dm.get("name", defaults.name if defaults else DamperSpec.name)
    if not isinstance(name, str) or not _IDENTIFIER.match(name):
        raise StudioInputError(f"{where}: field 'name' must be an identifier (letters, digits, _), got {name!r}")
    between = None
    if "between" in dm:
        b = dm["between"]
        if not isinstance(b, list) or len(b) != 2:
            raise StudioInputError(f"{where}: field 'between' must be two levels [lower, upper], got {b!r}")
        lo, hi = (_level(x, levels, where, "between") for x in b)
        if hi != lo + 1:
            raise StudioInputError(f"{where}: field 'between' is {b!r}: a damper connects the ground and the first "
                                   "level, or two adjacent levels (upper = lower + 1)")
        between = (lo, hi)
    return DamperSpec(model, params, v_max, stroke, name, between)


def _dampers(data: dict, st: dict, n: int, levels: tuple[str, ...], source: str) -> tuple[tuple[DamperSpec, ...], np.ndarray]:
    """The dampers and ``Gamma`` (n x n_d) from ``[damper]`` or ``[[dampers]]`` and ``[structure]
    damper_location``."""
    if "damper" in data and "dampers" in data:
        raise StudioInputError(f"{source}: give one [damper] table or [[dampers]] tables, not both")
    if "damper" in data:
        tables = [(_table(data, "damper", source), f"{source} [damper]")]
    elif "dampers" in data:
        tables = [(t, f"{source} [[dampers]] #{i + 1}") for i, t in enumerate(_tables(data, "dampers", source))]
        if not tables:
            raise StudioInputError(f"{source}: [[dampers]] is empty; a problem needs at least one damper")
    else:
        raise StudioInputError(f"{source}: missing table [damper] (or [[dampers]])")
    several = len(tables) > 1
    dampers = []
    for j, (t, where) in enumerate(tables):
        d = _damper(t, where, levels=levels)
        if "name" not in t:
            d = dataclasses.replace(d, name=f"damper{j + 1}" if several else "damper")
        dampers.append(d)
    names = [d.name for d in dampers]
    for d in dampers:
        if names.count(d.name) > 1:
            raise StudioInputError(f"{source}: damper name {d.name!r} used twice")
        if d.name in levels or d.name == "ground":
            raise StudioInputError(f"{source}: damper name {d.name!r} is a level's name; name it otherwise")
    where = f"{source} [structure]"
    if "damper_location" in st:
        gamma = _matrix(st, "damper_location", where)
        gamma = gamma.reshape(-1, 1) if gamma.ndim == 1 else gamma
        if gamma.ndim != 2 or gamma.shape[0] != n:
            raise StudioInputError(f"{where}: field 'damper_location' has {gamma.shape[0]} entries, expected {n}")
        if gamma.shape[1] != len(dampers):
            raise StudioInputError(f"{where}: field 'damper_location' has {gamma.shape[1]} column(s), the problem has "
                                   f"{len(dampers)} damper(s)")
        out = []
        for j, d in enumerate(dampers):
            inferred = between_from_column(gamma[:, j])
            if d.between is not None and d.between != inferred:
                raise StudioInputError(f"{source}: damper {d.name!r}: 'between' = {list(d.between)} disagrees with "
                                       f"its damper_location column {gamma[:, j].tolist()}; give one of them")
            out.append(dataclasses.replace(d, between=inferred))
        return tuple(out), gamma
    missing = [d.name for d in dampers if d.between is None]
    if missing:
        raise StudioInputError(f"{source}: damper(s) {', '.join(missing)} need 'between' = [lower, upper] (the levels "
                               "they connect, 0 the ground) or [structure] damper_location")
    return tuple(dampers), np.column_stack([damper_column(d.between, n) for d in dampers])


def _sensors(se: dict, levels: tuple[str, ...], dampers: tuple[DamperSpec, ...], source: str) -> SensorSpec:
    where = f"{source} [sensors]"
    d = SensorSpec()
    rate = _number(se, "sample_rate_hz", where, d.sample_rate_hz)
    lowpass = _number(se, "lowpass_hz", where, d.lowpass_hz, positive=False)
    if lowpass < 0 or lowpass >= rate / 2:
        raise StudioInputError(f"{where}: lowpass_hz {lowpass} must be 0 (no filter) or below the Nyquist frequency "
                               f"{rate / 2:g} Hz")
    noise = [_number(se, k, where, getattr(d, k), positive=False) for k in ("noise_disp_m", "noise_acc_m_s2",
                                                                             "noise_force_n")]
    channels = []
    for i, c in enumerate(_tables(se, "channels", f"{source} [sensors]")):
        cw = f"{where} channels #{i + 1}"
        check_keys(c, CHANNEL_KEYS, cw)
        quantity = c.get("measure")
        if quantity not in QUANTITIES:
            raise StudioInputError(f"{cw}: field 'measure' is {quantity!r}; known: {', '.join(QUANTITIES)}")
        if quantity in ("displacement", "acceleration"):
            if "at" not in c or "damper" in c:
                raise StudioInputError(f"{cw}: a {quantity} channel needs 'at' (a level) and no 'damper'")
            index = _level(c["at"], levels, cw, "at") - 1
            if index < 0:
                raise StudioInputError(f"{cw}: field 'at' is the ground, which does not move relative to itself")
        else:
            if "at" in c:
                raise StudioInputError(f"{cw}: a {quantity} channel needs 'damper' (a name or number), not 'at'")
            names = [dm.name for dm in dampers]
            ref = c.get("damper", 1 if len(dampers) == 1 else None)
            if isinstance(ref, str) and ref in names:
                index = names.index(ref)
            elif isinstance(ref, int) and not isinstance(ref, bool) and 1 <= ref <= len(dampers):
                index = ref - 1
            else:
                raise StudioInputError(f"{cw}: field 'damper' must name a damper ({', '.join(names)}) or number one "
                                       f"1..{len(dampers)}, got {ref!r}")
        channels.append(ChannelSpec(
            quantity, index, "",
            _number(c, "noise", cw, positive=False) if "noise" in c else None,
            _number(c, "lowpass_hz", cw, positive=False) if "lowpass_hz" in c else None,
            _number(c, "sample_rate_hz", cw) if "sample_rate_hz" in c else None))
    spec = SensorSpec(rate, lowpass, *noise, channels=tuple(channels))
    return resolve_layout(spec, levels, [dm.name for dm in dampers], [dm.between for dm in dampers], where)


def _reproduce(rp: dict, source: str) -> ReproduceSpec:
    where = f"{source} [reproduce]"
    controllers = []
    for i, c in enumerate(rp.get("controllers", [])):
        if isinstance(c, str):
            controllers.append((c, c))
        elif isinstance(c, dict) and set(c) <= {"label", "spec"} and isinstance(c.get("spec"), str):
            controllers.append((str(c.get("label", c["spec"])), c["spec"]))
        else:
            raise StudioInputError(f"{where}: controllers[{i}] must be a controller spec or {{label, spec}}, got {c!r}")
    labels = [c[0] for c in controllers]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise StudioInputError(f"{where}: controller label(s) {', '.join(dup)} used twice; give each a 'label'")
    sections = tuple(rp.get("sections", ()))
    for sec in sections:
        if sec not in REPRODUCE_SECTIONS:
            raise StudioInputError(unknown_key_message(str(sec), REPRODUCE_SECTIONS, where, "section"))
    design_damper = rp.get("design_damper", "")
    if design_damper not in ("", "identified", "nominal"):
        raise StudioInputError(f"{where}: field 'design_damper' is {design_damper!r}; known: identified, nominal")
    published = []
    for i, row in enumerate(_tables(rp, "published", where)):
        pw = f"{where} published #{i + 1}"
        for key in ("label", "record", "pga_g"):
            if key not in row:
                raise StudioInputError(f"{pw}: missing field '{key}'")
        if labels and row["label"] not in labels:
            raise StudioInputError(f"{pw}: label {row['label']!r} is none of the controllers ({', '.join(labels)})")
        values = {}
        for k, v in row.items():
            if k in ("label", "record", "pga_g"):
                continue
            arr = _matrix(row, k, pw)
            values[k] = arr.tolist() if arr.ndim else float(arr)
        published.append(PublishedRow(str(row["label"]), str(row["record"]), _number(row, "pga_g", pw), values))
    return ReproduceSpec(tuple(controllers), sections, design_damper, tuple(published), str(rp.get("source", "")))


def problem_from_dict(data: dict, source: str = "<dict>") -> Problem:
    """Build and validate a :class:`Problem` from the tables of a problem file (see :data:`SCHEMA`)."""
    check_keys(data, SCHEMA, source, "table")
    head = _table(data, "problem", source)
    if "structure" not in data:
        raise StudioInputError(f"{source}: missing table [structure]")
    st = _table(data, "structure", source)
    where = f"{source} [structure]"
    M, C, K, lam, kind = _structure(st, where)
    n = M.shape[0] if M.ndim == 2 else 0
    levels = level_names(n, kind)
    dampers, gamma = _dampers(data, st, n, levels, source)
    structure = validate_structure(M, C, K, gamma, lam, where, kind)
    truth = None
    if "truth_damper" in data:
        truth = _damper(_table(data, "truth_damper", source), f"{source} [truth_damper]", defaults=dampers[0],
                        levels=levels)
    sensors = _sensors(_table(data, "sensors", source), levels, dampers, source)

    si = _table(data, "simulation", source)
    where = f"{source} [simulation]"
    d = SimulationSpec()
    substeps = si.get("substeps", d.substeps)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise StudioInputError(f"{where}: field 'substeps' must be a positive integer, got {substeps!r}")
    simulation = SimulationSpec(substeps, _number(si, "time_scale", where, d.time_scale))
    check_loop_resolution(structure, sensors.sample_rate_hz, substeps, f"{source} [structure]")

    sh = _table(data, "shaker", source)
    shaker = {k: _number(sh, k, f"{source} [shaker]", d) for k, d in (("disp_m", 0.075), ("vel_m_s", 0.838), ("acc_m_s2", 24.5))}

    cases = []
    for i, c in enumerate(_tables(data, "cases", source)):
        where = f"{source} [[cases]] #{i + 1}"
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
    design.nmpc.validate(v_max=float(min(dm.v_max for dm in dampers)), where=f"{source} [design.nmpc]")
    return Problem(
        name=str(head.get("name", Path(source).stem)),
        description=str(head.get("description", "")),
        structure=structure,
        dampers=dampers,
        sensors=sensors,
        simulation=simulation,
        shaker=shaker,
        cases=tuple(cases),
        passive_sweep=sweep,
        design=design,
        truth_damper=truth,
        source=source,
        reproduce=_reproduce(_table(data, "reproduce", source), source),
    )


def _damper_table(d: DamperSpec, full: bool = True) -> dict:
    out = {"model": d.model, **{k: float(v) for k, v in d.params.items()}, "v_max": d.v_max, "stroke_m": d.stroke_m}
    if full:
        out["name"] = d.name
    return out


def _channel_table(c: ChannelSpec, levels: tuple[str, ...]) -> dict:
    out = {"measure": c.quantity}
    if c.quantity in ("displacement", "acceleration"):
        out["at"] = levels[c.index]
    else:
        out["damper"] = c.index + 1
    for key in ("noise", "lowpass_hz", "sample_rate_hz"):
        if getattr(c, key) is not None:
            out[key] = getattr(c, key)
    return out


def problem_to_dict(problem: Problem) -> dict:
    """A problem as the nested dict :func:`problem_from_dict` reads back (the tables of its file)."""
    st, se, si, ps = problem.structure, problem.sensors, problem.simulation, problem.passive_sweep
    gamma = st.damper_location
    out = {
        "problem": {"name": problem.name, "description": problem.description},
        "structure": {"kind": st.kind, "mass_kg": st.mass.tolist(), "damping_n_s_m": st.damping.tolist(),
                      "stiffness_n_m": st.stiffness.tolist(),
                      "damper_location": gamma[:, 0].tolist() if gamma.shape[1] == 1 else gamma.tolist(),
                      "ground_influence": st.ground_influence.tolist()},
        "sensors": {"sample_rate_hz": se.sample_rate_hz, "lowpass_hz": se.lowpass_hz, "noise_disp_m": se.noise_disp_m,
                    "noise_acc_m_s2": se.noise_acc_m_s2, "noise_force_n": se.noise_force_n,
                    "channels": [_channel_table(c, st.levels) for c in se.layout.channels]},
        "simulation": {"substeps": si.substeps, "time_scale": si.time_scale},
        "shaker": dict(problem.shaker),
        "cases": [{"record": c.record, "pga_g": c.pga_g} for c in problem.cases],
        "passive_sweep": {k: v for k, v in (("record", ps.record), ("pga_g", list(ps.pga_g)),
                                            ("voltages_v", list(ps.voltages_v))) if v},
        "design": {f.name: settings_as_table(getattr(problem.design, f.name))
                   for f in dataclasses.fields(problem.design)},
    }
    if problem.n_dampers == 1:
        out["damper"] = _damper_table(problem.damper)
    else:
        out["dampers"] = [_damper_table(d) for d in problem.dampers]
    if problem.truth_damper is not None:
        out["truth_damper"] = _damper_table(problem.truth_damper, full=False)
    rp = problem.reproduce
    if rp != ReproduceSpec():
        out["reproduce"] = {"controllers": [{"label": lab, "spec": spec} for lab, spec in rp.controllers],
                            "sections": list(rp.sections), "source": rp.source,
                            "published": [{"label": r.label, "record": r.record, "pga_g": r.pga_g, **r.values}
                                          for r in rp.published]}
        if rp.design_damper:
            out["reproduce"]["design_damper"] = rp.design_damper
    return out
