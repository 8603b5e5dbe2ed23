"""Build the programs of generated C, measure its size and time its step.

The shared-library build and the ctypes runtime (:func:`build`, :class:`GeneratedController`)
live in :mod:`studio.controllers.generated` (running generated C is a controller's business);
here: :func:`build_program` (the example and the timing harness), :func:`measure` (code size,
static data and stack frames of the objects alone), :func:`time_step` and
:func:`callgrind_instructions` (instructions per step).
"""

from __future__ import annotations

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
from studio.controllers.generated import (BuildError, GeneratedController, _key, _real_flag, compile_strict,
                                          read_manifest)
from studio.errors import StudioInputError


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
