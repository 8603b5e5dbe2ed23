"""Compile generated C with the strict flags, measure its size, and load it through ctypes.

:func:`build` compiles a directory written by :func:`studio.codegen.core.emit_program` into a
shared library (cached in :func:`studio.jit.cache_dir`, keyed by the sources and flags);
:func:`measure` compiles the objects alone and reads code size, static data and stack frames;
:class:`GeneratedController` runs the library as a studio controller (it reads the raw channels), so
``simulate`` can put the generated C in the loop.
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from studio import jit
from studio.controllers.base import RAW
from studio.codegen.core import REALS, STRICT_CFLAGS, read_manifest
from studio.errors import StudioError, StudioInputError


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


def build_program(directory: str | Path, which: str, output: str | Path, real: str | None = None) -> Path:
    """Compile the example (``which="example"``: CSV on stdin) or the timing harness
    (``"bench"``) together with the controller sources; strict flags."""
    d = Path(directory).resolve()
    m = read_manifest(d)
    if which not in ("example", "bench"):
        raise StudioInputError(f"which must be 'example' or 'bench', got {which!r}")
    output = Path(output).resolve()
    flags = _real_flag(m, real)
    program = hashlib.sha256((d / m["files"][which]).read_bytes()).hexdigest()[:16]
    cached = jit.cache_dir() / f"codegen_{m['name']}_{which}_{_key(d, m, flags + [program])}"
    if not cached.exists():  # the same sources and flags compile to the same program: build it once
        with tempfile.TemporaryDirectory() as tmp:
            tmp_exe = Path(tmp) / cached.name
            compile_strict([d / m["files"][which], *[d / s for s in m["files"]["sources"]]], tmp_exe, flags, cwd=d)
            shutil.move(str(tmp_exe), cached)
    output.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy2(cached, output)
    return output


@dataclass(frozen=True)
class SizeReport:
    """Sizes of the compiled controller (host compiler, ``-O2``), bytes.

    ``code_bytes``: text (code and read-only constants) of the controller objects;
    ``static_data_bytes``: their .data + .bss (mutable static data; 0 for SX controllers);
    ``state_bytes``: sizeof(``<name>_state``), which the application declares once;
    ``static_ram_bytes``: state plus static data; ``stack_bytes_bound``: the step's frame plus
    every frame in the CasADi and kernel files (an upper bound on the step's stack: no recursion);
    ``frames``: the stack frame of each function (gcc ``-fstack-usage``).
    """

    code_bytes: int
    static_data_bytes: int
    state_bytes: int
    static_ram_bytes: int
    stack_bytes_bound: int
    frames: dict

    def as_dict(self) -> dict:
        return {"code_bytes": self.code_bytes, "static_data_bytes": self.static_data_bytes,
                "state_bytes": self.state_bytes, "static_ram_bytes": self.static_ram_bytes,
                "stack_bytes_bound": self.stack_bytes_bound}


def measure(directory: str | Path, real: str | None = None) -> SizeReport:
    """Compile each controller source to an object (strict flags, ``-fstack-usage``) and read
    its sizes with binutils ``size``; sizeof(state) from the built library."""
    import json

    d = Path(directory).resolve()
    m = read_manifest(d)
    name = m["name"]
    memo = jit.cache_dir() / f"codegen_{name}_sizes_{_key(d, m, _real_flag(m, real) + ['-c', '-fstack-usage'])}.json"
    if memo.exists():  # sizes are a function of the sources, the flags and the compiler: measured once
        return SizeReport(**json.loads(memo.read_text()))
    size_tool = shutil.which("size")
    if size_tool is None:
        raise BuildError("binutils 'size' not found: cannot measure code size")
    text = data = 0
    frames: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for src in m["files"]["sources"]:
            obj = Path(tmp) / (Path(src).stem + ".o")
            compile_strict([d / src], obj, _real_flag(m, real) + ["-c", "-fstack-usage"], cwd=tmp)
            out = subprocess.run([size_tool, str(obj)], capture_output=True, text=True, check=True).stdout
            t, da, bss = (int(x) for x in out.splitlines()[1].split()[:3])
            text += t
            data += da + bss
            su = obj.with_suffix(".su")
            for line in su.read_text().splitlines():
                parts = line.split("\t")
                fn = parts[0].rsplit(":", 1)[-1]
                frames[f"{src}:{fn}"] = int(parts[1])
    lib = GeneratedController(d, real=real)
    state = lib.state_bytes
    step = frames.get(f"{name}.c:{name}_step", 0)
    casadi = sum(v for k, v in frames.items() if k.startswith((f"{name}_casadi.c:", f"{name}_kernels.c:")))
    report = SizeReport(text, data, state, state + data, step + casadi, frames)
    tmp = memo.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(dataclasses.asdict(report)))
    os.replace(tmp, memo)
    return report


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



def time_step(directory: str | Path, raw: np.ndarray, repeats: int = 10, real: str | None = None) -> dict:
    """Time ``<name>_step`` in C over the raw channels ``raw`` (n_inputs x N), ``repeats`` times.

    Compiles the generated timing harness (strict flags, ``-O2``) and runs it; every call is timed
    with ``clock_gettime`` (the figures include the timer's own overhead, reported as
    ``timer_overhead_ns``); ``untimed_mean_ns`` is the mean per call of a pass with no timer.
    Returns the harness's JSON: samples, repeats, median_ns, p99_ns, max_ns, timer_overhead_ns,
    untimed_mean_ns, checksum.
    """
    import json

    raw = np.asarray(raw, dtype=float)
    with tempfile.TemporaryDirectory() as tmp:
        exe = build_program(directory, "bench", Path(tmp) / "bench", real=real)
        data = Path(tmp) / "raw.bin"
        np.ascontiguousarray(raw.T, dtype="<f8").tofile(data)
        proc = subprocess.run([str(exe), str(data), str(int(repeats))], capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"timing harness failed: {proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def callgrind_instructions(directory: str | Path, raw: np.ndarray, real: str | None = None) -> dict:
    """Instructions per ``<name>_step`` on this host, counted by ``valgrind --tool=callgrind``
    (deterministic, unlike the nanoseconds): the timing harness over ``raw`` (n_inputs x N) once,
    collecting only inside the step; the harness calls it twice per sample (a timed and an
    untimed pass). Returns ``instructions_per_step`` (mean, inclusive of everything the step
    calls), ``calls`` and ``valgrind`` (its version); raises :class:`BuildError` without valgrind."""
    import re as _re

    vg = shutil.which("valgrind")
    if vg is None:
        raise BuildError("valgrind not found (Debian: apt-get install valgrind; see .ci/setup-system)")
    raw = np.asarray(raw, dtype=float)
    name = read_manifest(directory)["name"]
    with tempfile.TemporaryDirectory() as tmp:
        exe = build_program(directory, "bench", Path(tmp) / "bench", real=real)
        data = Path(tmp) / "raw.bin"
        np.ascontiguousarray(raw.T, dtype="<f8").tofile(data)
        out = Path(tmp) / "callgrind.out"
        proc = subprocess.run([vg, "--tool=callgrind", f"--toggle-collect={name}_step", f"--callgrind-out-file={out}",
                               str(exe), str(data), "1"], capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"callgrind run failed: {proc.stderr[-2000:]}")
        text = out.read_text()
        version = subprocess.run([vg, "--version"], capture_output=True, text=True).stdout.strip()
    m = _re.search(r"^(?:summary|totals):\s+(\d+)", text, _re.M)
    if m is None:
        raise BuildError("callgrind wrote no instruction total")
    calls = 2 * raw.shape[1]
    return {"instructions_per_step": int(m.group(1)) / calls, "calls": calls, "valgrind": version}
