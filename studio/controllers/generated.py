"""Generated C as a studio controller: the folder format, its shared-library build, the ctypes runtime.

A folder written by :func:`studio.codegen.generate` (or ``studio codegen``) declares itself in
``codegen.json`` (:func:`read_manifest`). :func:`build` compiles its sources with the strict flags
(:data:`STRICT_CFLAGS`) into a shared library, cached in :func:`studio.jit.cache_dir` keyed by
the sources, flags and compiler; :class:`GeneratedController` runs that library through ctypes
as a controller that reads the raw channels, so ``simulate`` can put the generated C in the loop;
:func:`load_generated` is the controller kind ``c:DIR``: it first checks that the folder samples,
filters and saturates like the problem it is used on (:func:`check_problem`).

This is the runtime half of code generation: the emitter (:mod:`studio.codegen`) writes the
folder and imports its format from here, so running generated C needs nothing above the
controllers layer.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from studio import jit
from studio.controllers.base import RAW
from studio.errors import StudioError, StudioInputError
from studio.fileio import read_json

STRICT_CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wconversion", "-Wdouble-promotion", "-O2")
REALS = ("double", "float")
MANIFEST = "codegen.json"
MANIFEST_FORMAT = "studio-codegen"
MANIFEST_VERSION = 1


def read_manifest(directory: str | Path) -> dict:
    """The manifest of a directory written by :func:`emit_program`; clear errors otherwise."""
    d = Path(directory)
    path = d / MANIFEST
    if not d.is_dir():
        raise StudioInputError(f"generated-code directory not found: {d}")
    if not path.is_file():
        raise StudioInputError(f"{d}: no {MANIFEST} (not a directory written by `studio codegen`)")
    m = read_json(path, "manifest")
    if m.get("format") != MANIFEST_FORMAT or m.get("format_version") != MANIFEST_VERSION:
        raise StudioInputError(f"{path}: field 'format'/'format_version' is {m.get('format')!r}/"
                               f"{m.get('format_version')!r}, expected {MANIFEST_FORMAT!r}/{MANIFEST_VERSION}")
    for key in ("name", "files", "inputs", "n_states", "output_range"):
        if key not in m:
            raise StudioInputError(f"{path}: missing field '{key}'")
    return m


class BuildError(StudioError, RuntimeError):
    """The C compiler rejected generated code (with the compiler's message)."""


def compiler() -> str:
    cc = jit.c_compiler()
    if cc is None:
        raise BuildError("no C compiler found (set CC, or install gcc)")
    return cc


def _real_flag(manifest: dict, real: str | None) -> list[str]:
    real = real or manifest["real"]
    if real not in REALS:
        raise StudioInputError(f"real must be one of {REALS}, got {real!r}")
    return [f"-D{manifest['name'].upper()}_REAL={real}"]


def compile_strict(sources, output: Path, extra: list[str] = (), cwd: Path | None = None) -> None:
    """``cc -std=c99 -pedantic -Wall -Wextra -Werror -O2 [extra] sources -o output -lm``; any
    warning fails (:class:`BuildError` with the compiler output)."""
    cmd = [compiler(), *STRICT_CFLAGS, *extra, *[str(s) for s in sources], "-o", str(output), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    if proc.returncode != 0 or proc.stderr.strip():
        raise BuildError(f"{' '.join(cmd)} failed:\n{proc.stderr[-4000:]}")


def _key(directory: Path, manifest: dict, flags: list[str]) -> str:
    h = hashlib.sha256()
    for f in manifest["files"]["sources"] + manifest["files"]["headers"]:
        if not (directory / f).is_file():
            raise StudioInputError(f"{directory}: the generated file {f} listed in codegen.json is missing "
                                   "(regenerate the folder with studio codegen)")
        h.update((directory / f).read_bytes())
    h.update(" ".join([compiler(), *STRICT_CFLAGS, *flags]).encode())
    return h.hexdigest()[:20]


def build(directory: str | Path, real: str | None = None) -> Path:
    """Compile the controller sources of ``directory`` with the strict flags into a shared
    library (``-fPIC -shared``), cached; returns its path. ``real``: ``"double"`` or ``"float"``
    (default: the generated default)."""
    d = Path(directory).resolve()
    m = read_manifest(d)
    flags = _real_flag(m, real) + ["-fPIC", "-shared"]
    lib = jit.cache_dir() / f"codegen_{m['name']}_{_key(d, m, flags)}.so"
    if lib.exists():
        return lib
    with tempfile.TemporaryDirectory() as tmp:
        tmp_lib = Path(tmp) / lib.name
        compile_strict([d / s for s in m["files"]["sources"]], tmp_lib, flags, cwd=d)
        shutil.move(str(tmp_lib), lib)
    return lib


class GeneratedController:
    """Generated C loaded through ctypes, as a studio controller.

    It ``reads`` :data:`~studio.controllers.base.RAW`: :meth:`step` takes the raw channels in the order of the manifest's
    inputs (the problem's raw channels; the paper's :data:`studio.models.sensors.RAW_NAMES`), SI units, and returns
    the voltage (V). After each
    step ``fault_code`` holds the sample's fault bits; ``fault`` is True once any sample since
    :meth:`reset` was faulty (``fault_latched`` its bits, ``fault_count`` how many).
    """

    reads = RAW
    damper = True

    def __init__(self, directory: str | Path, real: str | None = None):
        self.directory = Path(directory)
        self.manifest = read_manifest(self.directory)
        self.real = real or self.manifest["real"]
        self.library = build(self.directory, self.real)
        self.name = self.kind = f"c_{self.manifest['name']}"
        cname = self.manifest["name"]
        creal = ctypes.c_float if self.real == "float" else ctypes.c_double
        self._creal = creal
        self.n_inputs = len(self.manifest["inputs"])
        self.n_states = int(self.manifest["n_states"])

        class Measurements(ctypes.Structure):
            _fields_ = [(ch["name"], creal) for ch in self.manifest["inputs"]]

        self.n_outputs = int(self.manifest.get("n_outputs", 1))
        extra = [("voltages_v", creal * self.n_outputs)] if self.n_outputs > 1 else []

        class Outputs(ctypes.Structure):
            _fields_ = [("voltage_v", creal), *extra, ("fault", ctypes.c_uint)]

        dll = ctypes.CDLL(str(self.library))
        self._dll = dll
        built = ctypes.c_uint.in_dll(dll, f"{cname}_real_bytes").value
        if built != ctypes.sizeof(creal):
            raise BuildError(f"{self.library}: built with {built}-byte reals, loaded as {self.real} "
                             f"({ctypes.sizeof(creal)} bytes)")
        self._init = getattr(dll, f"{cname}_init")
        self._step = getattr(dll, f"{cname}_step")
        self._size = getattr(dll, f"{cname}_state_size")
        self._get = getattr(dll, f"{cname}_get_state")
        self._init.restype = None
        self._step.restype = ctypes.c_uint
        self._size.restype = ctypes.c_ulong
        self._get.restype = None
        self.state_bytes = int(self._size())
        # an array of doubles: aligned like the struct (its members are at most 8-byte aligned)
        State = ctypes.c_double * ((self.state_bytes + 7) // 8)
        self._state = State()
        self._init.argtypes = [ctypes.POINTER(State)]
        self._step.argtypes = [ctypes.POINTER(State), ctypes.POINTER(Measurements), ctypes.POINTER(Outputs)]
        self._get.argtypes = [ctypes.POINTER(State), ctypes.POINTER(creal)]
        self._meas, self._out = Measurements(), Outputs()
        self._fields = [ch["name"] for ch in self.manifest["inputs"]]
        self._xbuf = (creal * max(self.n_states, 1))()
        self.reset()

    def reset(self) -> None:
        self._init(self._state)
        self.fault_code = 0
        self.fault_latched = 0
        self.fault_count = 0

    @property
    def fault(self) -> bool:
        return self.fault_latched != 0

    @property
    def state(self) -> np.ndarray:
        """All states (the manifest's blocks in order), as float64."""
        self._get(self._state, self._xbuf)
        return np.array(self._xbuf[:self.n_states], dtype=float)

    def step(self, raw) -> float:
        raw = np.asarray(raw, dtype=float).reshape(-1)
        if raw.size != self.n_inputs:
            raise StudioInputError(f"{self.name}: step takes {self.n_inputs} raw channels, got {raw.size}")
        for f, x in zip(self._fields, raw):
            setattr(self._meas, f, x)
        code = int(self._step(self._state, self._meas, self._out))
        self.fault_code = code
        if code:
            self.fault_latched |= code
            self.fault_count += 1
        if self.n_outputs > 1:
            return np.array(self._out.voltages_v[:self.n_outputs], dtype=float)
        return float(self._out.voltage_v)

    def run(self, raw: np.ndarray) -> np.ndarray:
        """Voltages (V) for raw channels (n_inputs x N), from the current state (outputs x N for
        several dampers)."""
        raw = np.asarray(raw, dtype=float)
        v = np.array([self.step(raw[:, k]) for k in range(raw.shape[1])])
        return v.T if v.ndim == 2 else v


def problem_summary(problem) -> dict:
    """What the generated C depends on in a problem: checked when the C is used on a problem."""
    s = problem.sensors
    return {"name": problem.name, "sample_rate_hz": s.sample_rate_hz, "lowpass_hz": s.lowpass_hz,
            "v_max": problem.damper.v_max, "stroke_m": problem.damper.stroke_m, "raw_channels": list(s.raw_names)}


def check_problem(summary: dict, problem, source: str) -> None:
    """Raise :class:`StudioInputError` if ``problem`` samples, filters or saturates differently."""
    here = problem_summary(problem)
    if not isinstance(summary, dict):
        raise StudioInputError(f"{source}: field 'problem' must be a table, got {summary!r}")
    for key in ("sample_rate_hz", "lowpass_hz", "v_max"):
        if key not in summary:
            raise StudioInputError(f"{source}: missing field 'problem.{key}'")
        value = summary[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise StudioInputError(f"{source}: field 'problem.{key}' must be a finite number, got {value!r}")
        if abs(float(value) - float(here[key])) > 1e-12 * max(1.0, abs(here[key])):
            raise StudioInputError(f"{source}: field 'problem.{key}' is {summary[key]}, the problem "
                                   f"{problem.name!r} has {here[key]}")
    if "raw_channels" in summary and list(summary["raw_channels"]) != here["raw_channels"]:
        raise StudioInputError(f"{source}: field 'problem.raw_channels' is {summary['raw_channels']}, the problem "
                               f"{problem.name!r} measures {here['raw_channels']}")


def load_generated(directory, problem) -> GeneratedController:
    """The generated C in ``directory`` (written by :func:`studio.codegen.generate`), built and
    loaded, after checking that it samples, filters and saturates like ``problem``."""
    manifest = read_manifest(directory)
    summary = manifest.get("meta", {}).get("problem")
    if summary:
        check_problem(summary, problem, f"{directory}/codegen.json")
    return GeneratedController(directory)
