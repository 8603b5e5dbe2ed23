"""Study specifications: what to run, as data (a TOML file or a dict).

A study crosses records x PGA levels x time scales x controllers x uncertainty samples. The
file format (all tables except ``[records]`` and ``[intensity]`` optional)::

    [study]
    name = "kt-suite"                  # default: the file's stem
    seed = 7                           # root of every random draw (uncertainty, sensor noise)
    problem = "problems/x.toml"        # default: the paper's testbed (CLI --problem overrides)
    controllers = ["without", "passive:0", "passive:4", "passive:8"]
    metrics = ["peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm"]  # summary and figures
    passive_reference = "passive:4"    # default: passive:4 if listed, else the first passive:V
    without_reference = "without"      # default: "without" if listed
    batch_size = 16                    # cases per Dask task; default: chosen from the study size
    figures = true

    [records]
    names = ["el-centro", "northridge"]     # packaged records
    files = ["records/RSN6.AT2"]            # AT2 files
    folders = ["records/ngawest"]           # every *.AT2 in a folder
    [[records.stochastic]]                  # generated suites (studio.excitation.suite)
    n = 44
    seed = 1
    duration_s = 20.0                       # further keys: dt, omega_f, zeta_f, envelope, ...

    [intensity]
    pga_g = [0.1, 0.2, 0.3, 0.4]
    time_scale = 4.0                        # or a list; default: the problem's

    [bound]                                 # the clairvoyant semi-active bound (studio.bound), optional
    drift_of = ["passive:4", "lpv"]         # one bound task per case and entry: drift <= that controller's
    objective = "peak"                      # or "rms"
    substeps = 2                            # RK4 substeps per sample in the solver
    delta_mm_s = 1.0                        # smoothing of the Coulomb sign in the solver (mm/s)

    [uncertainty]
    samples = 8                             # uncertainty samples per case
    include_nominal = false                 # sample 0 is the nominal plant
    damper_pct = 20.0                       # +-% on every damper parameter, or a table per parameter
    mass_pct = 10.0                         # +-% on each floor mass
    stiffness_pct = 10.0                    # +-% on each story stiffness
    sensor_noise = true                     # seeded white noise at the problem's sensor levels

Relative paths are relative to the spec file. Every error names the file, the table and the
field at fault (:class:`~studio.errors.StudioInputError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from studio.fileio import read_toml
from studio.metrics import METRICS
from studio.errors import StudioInputError
from studio.frontier import passive_voltage

#: kanai_tajimi / suite arguments a stochastic record table may set
STOCHASTIC_KEYS = ("duration_s", "dt", "omega_g", "zeta_g", "omega_f", "zeta_f", "envelope")
DEFAULT_METRICS = ("peak_acc2_cm_s2", "rms_acc2_cm_s2", "peak_drift_cm")
DEFAULT_CONTROLLERS = ("without", "passive:0", "passive:4", "passive:8")

_TABLES = {
    "study": ("name", "seed", "problem", "controllers", "metrics", "passive_reference", "without_reference",
              "batch_size", "figures"),
    "records": ("names", "files", "folders", "stochastic"),
    "intensity": ("pga_g", "time_scale"),
    "uncertainty": ("samples", "include_nominal", "damper_pct", "mass_pct", "stiffness_pct", "sensor_noise"),
    "bound": ("drift_of", "objective", "substeps", "delta_mm_s"),
}
#: the label of a bound task in a study's rows: ``bound@<controller whose drift is the limit>``
BOUND_PREFIX = "bound@"


@dataclass(frozen=True)
class StochasticSuite:
    """``n`` generated records, ``studio.excitation.suite(n, seed, **params)``, named ``prefix-000``..."""

    n: int
    seed: int
    prefix: str = "kt"
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class RecordSources:
    """Where the records come from: packaged names, AT2 files, folders of AT2 files, suites."""

    names: tuple[str, ...] = ()
    files: tuple[Path, ...] = ()
    folders: tuple[Path, ...] = ()
    stochastic: tuple[StochasticSuite, ...] = ()

    @property
    def empty(self) -> bool:
        return not (self.names or self.files or self.folders or self.stochastic)


@dataclass(frozen=True)
class UncertaintySpec:
    """Seeded plant and sensor uncertainty; percentages are half-widths of uniform draws.

    ``damper_pct`` maps a damper parameter name to its +-% (key ``"*"``: every parameter).
    """

    samples: int = 1
    include_nominal: bool = False
    damper_pct: dict[str, float] = field(default_factory=dict)
    mass_pct: float = 0.0
    stiffness_pct: float = 0.0
    sensor_noise: bool = False

    @property
    def perturbs_plant(self) -> bool:
        return bool(self.mass_pct or self.stiffness_pct or any(self.damper_pct.values()))


@dataclass(frozen=True)
class BoundSpec:
    """Bound tasks of a study: for every case (record, PGA, time scale, uncertainty sample) and
    every controller of ``drift_of``, the clairvoyant bound with the drift of that controller on
    that case as the limit (:func:`studio.bound.semi_active_bound`). Each is one Dask task."""

    drift_of: tuple[str, ...]
    objective: str = "peak"
    substeps: int = 2
    delta_mm_s: float = 1.0

    def labels(self) -> tuple[str, ...]:
        """The rows' controller labels of the bound tasks, ``bound@<controller>``."""
        return tuple(BOUND_PREFIX + c for c in self.drift_of)


@dataclass(frozen=True)
class StudySpec:
    """A validated study specification (see the module docstring for the file format)."""

    name: str
    records: RecordSources
    pga_g: tuple[float, ...]
    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    time_scales: tuple[float, ...] | None = None  # None: the problem's time scale
    uncertainty: UncertaintySpec = field(default_factory=UncertaintySpec)
    metrics: tuple[str, ...] = DEFAULT_METRICS
    seed: int = 0
    problem: Path | None = None
    passive_reference: str | None = None
    without_reference: str | None = None
    batch_size: int | None = None
    figures: bool = True
    bound: BoundSpec | None = None
    source: str = "<dict>"
    base_dir: Path = field(default_factory=Path.cwd)

    def where(self, table: str, key: str | None = None) -> str:
        """``"FILE: [table] key"``, for error messages."""
        return f"{self.source}: [{table}]" + (f" {key}" if key else "")


def load_spec(path: str | Path) -> StudySpec:
    """Read and validate a study spec file (TOML)."""
    p = Path(path)
    data = read_toml(p, "study spec")
    return spec_from_dict(data, source=str(p), base_dir=p.resolve().parent, default_name=p.stem)


# ---- field checkers ----------------------------------------------------------------------------
def _where(source: str, table: str, key: str) -> str:
    return f"{source}: [{table}] {key}"


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _positive_number(x, where: str) -> float:
    if not _is_number(x) or not math.isfinite(x) or x <= 0:
        raise StudioInputError(f"{where} = {x!r}: must be a positive number")
    return float(x)


def _percent(x, where: str) -> float:
    if not _is_number(x) or not math.isfinite(x) or not 0 <= x < 100:
        raise StudioInputError(f"{where} = {x!r}: must be a percentage in [0, 100)")
    return float(x)


def _int(x, where: str, minimum: int) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < minimum:
        raise StudioInputError(f"{where} = {x!r}: must be an integer >= {minimum}")
    return int(x)


def _bool(x, where: str) -> bool:
    if not isinstance(x, bool):
        raise StudioInputError(f"{where} = {x!r}: must be true or false")
    return x


def _string(x, where: str) -> str:
    if not isinstance(x, str) or not x.strip():
        raise StudioInputError(f"{where} = {x!r}: must be a non-empty string")
    return x.strip()


def _string_list(x, where: str) -> tuple[str, ...]:
    if isinstance(x, str):
        x = [x]
    if not isinstance(x, list):
        raise StudioInputError(f"{where} = {x!r}: must be a list of strings")
    return tuple(_string(v, f"{where}[{i}]") for i, v in enumerate(x))


def _number_list(x, where: str) -> tuple[float, ...]:
    if _is_number(x):
        x = [x]
    if not isinstance(x, list) or not x:
        raise StudioInputError(f"{where} = {x!r}: must be a number or a non-empty list of numbers")
    values = tuple(_positive_number(v, f"{where}[{i}]") for i, v in enumerate(x))
    if len(set(values)) != len(values):
        raise StudioInputError(f"{where} = {x!r}: values repeat")
    return values


def _table(data: dict, name: str, source: str, required: bool = False) -> dict:
    if name not in data:
        if required:
            raise StudioInputError(f"{source}: missing table [{name}]")
        return {}
    t = data[name]
    if not isinstance(t, dict):
        raise StudioInputError(f"{source}: [{name}] must be a table, got {t!r}")
    unknown = sorted(set(t) - set(_TABLES[name]))
    if unknown:
        raise StudioInputError(f"{source}: [{name}] unknown field(s) {', '.join(unknown)}; "
                               f"known: {', '.join(_TABLES[name])}")
    return t


def _path(x, where: str, base_dir: Path) -> Path:
    p = Path(_string(x, where)).expanduser()
    return p if p.is_absolute() else base_dir / p


def _stochastic(x, source: str) -> tuple[StochasticSuite, ...]:
    items = [x] if isinstance(x, dict) else x
    if not isinstance(items, list):
        raise StudioInputError(f"{source}: [records] stochastic must be a table or an array of tables")
    suites = []
    for i, item in enumerate(items):
        where = f"{source}: [[records.stochastic]] #{i + 1}"
        if not isinstance(item, dict):
            raise StudioInputError(f"{where}: must be a table, got {item!r}")
        allowed = ("n", "seed", "prefix", *STOCHASTIC_KEYS)
        unknown = sorted(set(item) - set(allowed))
        if unknown:
            hint = " (the intensity comes from [intensity] pga_g)" if "pga_g" in unknown else ""
            raise StudioInputError(f"{where}: unknown field(s) {', '.join(unknown)}{hint}; known: {', '.join(allowed)}")
        if "n" not in item:
            raise StudioInputError(f"{where}: missing field 'n' (number of records)")
        n = _int(item["n"], f"{where} n", 1)
        seed = _int(item.get("seed", 0), f"{where} seed", 0)
        prefix = _string(item.get("prefix", "kt"), f"{where} prefix")
        params = {}
        for key in STOCHASTIC_KEYS:
            if key not in item:
                continue
            if key == "envelope":
                env = item[key]
                if not isinstance(env, list) or len(env) != 3 or not all(_is_number(v) for v in env):
                    raise StudioInputError(f"{where} envelope = {env!r}: must be [t1_s, t2_s, c_per_s]")
                params[key] = tuple(float(v) for v in env)
            else:
                params[key] = _positive_number(item[key], f"{where} {key}")
        suites.append(StochasticSuite(n, seed, prefix, params))
    return tuple(suites)


def _damper_pct(x, where: str) -> dict[str, float]:
    if _is_number(x):
        return {"*": _percent(x, where)}
    if isinstance(x, dict):
        return {str(k): _percent(v, f"{where}.{k}") for k, v in x.items()}
    raise StudioInputError(f"{where} = {x!r}: must be a percentage or a table of parameter = percentage")


def spec_from_dict(data: dict, source: str = "<dict>", base_dir: str | Path | None = None,
                   default_name: str = "study") -> StudySpec:
    """Validate a parsed spec (the TOML's tables as nested dicts) into a :class:`StudySpec`.

    Parameters
    ----------
    data : the spec as dict of tables
    source : name used in error messages (the file path)
    base_dir : directory that relative paths are relative to (default: the working directory)
    """
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    if not isinstance(data, dict):
        raise StudioInputError(f"{source}: a study spec must be a table of tables")
    unknown = sorted(set(data) - set(_TABLES))
    if unknown:
        raise StudioInputError(f"{source}: unknown table(s) {', '.join(unknown)}; known: {', '.join(_TABLES)}")

    st = _table(data, "study", source)
    w = lambda key: _where(source, "study", key)  # noqa: E731
    name = _string(st.get("name", default_name), w("name"))
    seed = _int(st.get("seed", 0), w("seed"), 0)
    problem = _path(st["problem"], w("problem"), base) if "problem" in st else None
    controllers = _string_list(st.get("controllers", list(DEFAULT_CONTROLLERS)), w("controllers"))
    if not controllers:
        raise StudioInputError(f"{w('controllers')}: list at least one controller")
    dup = sorted({c for c in controllers if controllers.count(c) > 1})
    if dup:
        raise StudioInputError(f"{w('controllers')}: listed twice: {', '.join(dup)}")
    metrics = _string_list(st.get("metrics", list(DEFAULT_METRICS)), w("metrics"))
    if not metrics:
        raise StudioInputError(f"{w('metrics')}: list at least one metric")
    known = list(METRICS)
    for i, m in enumerate(metrics):
        if m not in known:
            raise StudioInputError(f"{w('metrics')}[{i}] = {m!r}: unknown metric; known: {', '.join(known)}")
    refs = {}
    for key in ("passive_reference", "without_reference"):
        if key in st:
            refs[key] = _string(st[key], w(key))
            if refs[key] not in controllers:
                raise StudioInputError(f"{w(key)} = {refs[key]!r}: not one of the study's controllers "
                                       f"({', '.join(controllers)})")
    batch_size = _int(st["batch_size"], w("batch_size"), 1) if "batch_size" in st else None
    figures = _bool(st.get("figures", True), w("figures"))

    rt = _table(data, "records", source, required=True)
    w = lambda key: _where(source, "records", key)  # noqa: E731
    records = RecordSources(
        names=_string_list(rt.get("names", []), w("names")),
        files=tuple(_path(p, f"{w('files')}[{i}]", base) for i, p in enumerate(_string_list(rt.get("files", []), w("files")))),
        folders=tuple(_path(p, f"{w('folders')}[{i}]", base)
                      for i, p in enumerate(_string_list(rt.get("folders", []), w("folders")))),
        stochastic=_stochastic(rt["stochastic"], source) if "stochastic" in rt else (),
    )
    if records.empty:
        raise StudioInputError(f"{source}: [records] lists no records (names, files, folders or stochastic)")

    it = _table(data, "intensity", source, required=True)
    if "pga_g" not in it:
        raise StudioInputError(f"{source}: [intensity] missing field 'pga_g'")
    pga = _number_list(it["pga_g"], _where(source, "intensity", "pga_g"))
    ts = _number_list(it["time_scale"], _where(source, "intensity", "time_scale")) if "time_scale" in it else None

    ut = _table(data, "uncertainty", source)
    w = lambda key: _where(source, "uncertainty", key)  # noqa: E731
    unc = UncertaintySpec(
        samples=_int(ut.get("samples", 1), w("samples"), 1),
        include_nominal=_bool(ut.get("include_nominal", False), w("include_nominal")),
        damper_pct=_damper_pct(ut["damper_pct"], w("damper_pct")) if "damper_pct" in ut else {},
        mass_pct=_percent(ut.get("mass_pct", 0.0), w("mass_pct")),
        stiffness_pct=_percent(ut.get("stiffness_pct", 0.0), w("stiffness_pct")),
        sensor_noise=_bool(ut.get("sensor_noise", False), w("sensor_noise")),
    )
    if unc.samples > 1 and not unc.perturbs_plant and not unc.sensor_noise:
        raise StudioInputError(f"{w('samples')} = {unc.samples}: the samples would all be identical; set "
                               "damper_pct, mass_pct, stiffness_pct or sensor_noise")
    if unc.include_nominal and unc.samples < 2 and unc.perturbs_plant:
        raise StudioInputError(f"{w('samples')} = {unc.samples}: with include_nominal = true, samples counts the "
                               "nominal plant too; use samples >= 2")

    bound = _bound(data, source, controllers, refs.get("passive_reference")) if "bound" in data else None

    return StudySpec(name=name, records=records, pga_g=pga, controllers=controllers, time_scales=ts,
                     uncertainty=unc, metrics=metrics, seed=seed, problem=problem,
                     passive_reference=refs.get("passive_reference"), without_reference=refs.get("without_reference"),
                     batch_size=batch_size, figures=figures, bound=bound, source=source, base_dir=base)


def _bound(data: dict, source: str, controllers: tuple[str, ...], passive_reference: str | None) -> BoundSpec:
    bt = _table(data, "bound", source)
    w = lambda key: _where(source, "bound", key)  # noqa: E731
    # the default follows the plan's passive reference: passive:4 if listed, else the first passive:V
    passives = [c for c in controllers if passive_voltage(c) is not None]
    default = passive_reference or next((c for c in passives if passive_voltage(c) == 4.0), None) or \
        next(iter(passives), None)
    if "drift_of" in bt:
        drift_of = _string_list(bt["drift_of"], w("drift_of"))
    elif default is not None:
        drift_of = (default,)
    else:
        raise StudioInputError(f"{w('drift_of')}: missing, and the study has no passive:V controller to default to")
    if not drift_of:
        raise StudioInputError(f"{w('drift_of')}: list at least one controller")
    for i, c in enumerate(drift_of):
        if c not in controllers:
            raise StudioInputError(f"{w('drift_of')}[{i}] = {c!r}: not one of the study's controllers "
                                   f"({', '.join(controllers)})")
        if c == "without":
            raise StudioInputError(f"{w('drift_of')}[{i}] = 'without': the structure without damper has no "
                                   "semi-active bound")
    if len(set(drift_of)) != len(drift_of):
        raise StudioInputError(f"{w('drift_of')}: controllers repeat")
    objective = _string(bt.get("objective", "peak"), w("objective"))
    if objective not in ("peak", "rms"):
        raise StudioInputError(f"{w('objective')} = {objective!r}: must be 'peak' or 'rms'")
    substeps = _int(bt.get("substeps", 2), w("substeps"), 1)
    delta = _positive_number(bt.get("delta_mm_s", 1.0), w("delta_mm_s"))
    return BoundSpec(drift_of, objective, substeps, delta)
