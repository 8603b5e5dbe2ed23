"""Generated C on microcontrollers: cross-compile for Cortex-M and count instructions under qemu.

Two targets (:data:`TARGETS`): ``cortex-m4f`` (single-precision FPU, float build, qemu board
``mps2-an386``) and ``cortex-m7`` (double FPU, double build, ``mps2-an500``). :func:`cross_build`
compiles a generated directory's controller sources with ``arm-none-eabi-gcc`` (the strict
flags, ``-O2``, one section per function and data item) together with its replay harness
``<name>_target.c`` and links them for the board with ``--gc-sections`` and newlib's semihosting
(``--specs=rdimon.specs``); :func:`replay` runs the image on ``qemu-system-arm -icount`` (every
instruction advances the virtual clock by the same step, so the harness's SysTick counts
instructions, not host time) over recorded raw measurements.

The figures are deterministic: the same sources and inputs give the same counts on any host.
``instructions_per_step`` comes from the SysTick ticks of each step, corrected by the ticks of
an empty measurement and scaled by a calibration block of 1,000 instructions measured in the same
run (resolution about one instruction). Sizes come from the linker map, counting only the input
sections of the controller's own objects that the link kept.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from studio.controllers.generated import STRICT_CFLAGS, BuildError, read_manifest
from studio.errors import StudioInputError

CROSS_CC = "arm-none-eabi-gcc"
QEMU = "qemu-system-arm"
#: qemu's -icount shift: 2^5 ns of virtual time per instruction; SysTick runs at 25 MHz on the
#: MPS2 boards, so one tick is 1.25 instructions
ICOUNT_SHIFT = 5


@dataclass(frozen=True)
class Target:
    """A Cortex-M core: its compiler flags, its precision and the qemu board that emulates it."""

    name: str
    cpu_flags: tuple[str, ...]
    real: str
    machine: str
    clock_hz: float  # a typical part's clock, to turn instructions into time (an estimate only)


TARGETS = {
    "cortex-m4f": Target("cortex-m4f", ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"),
                         "float", "mps2-an386", 168e6),
    "cortex-m7": Target("cortex-m7", ("-mcpu=cortex-m7", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv5-d16"),
                        "double", "mps2-an500", 480e6),
}


def missing_tools() -> list[str]:
    """The cross toolchain and emulator programs not found on this machine (empty: all there)."""
    return [t for t in (CROSS_CC, "arm-none-eabi-size", QEMU) if shutil.which(t) is None]


def _target(name: str) -> Target:
    if name not in TARGETS:
        raise StudioInputError(f"unknown target {name!r}; known: {', '.join(TARGETS)}")
    return TARGETS[name]


def _support_file(name: str) -> Path:
    return Path(str(resources.files("studio.codegen") / "targets" / name))


@dataclass(frozen=True)
class CrossBuild:
    """A linked replay image: ``elf``, and the sizes (bytes) of the controller's kept sections:
    ``text_bytes`` (code and constants: flash), ``data_bytes`` (initialised data: flash and RAM),
    ``bss_bytes`` (zeroed data: RAM)."""

    target: Target
    real: str
    elf: Path
    text_bytes: int
    data_bytes: int
    bss_bytes: int
    exported: tuple[str, ...]


def _kept_sizes(map_text: str, objects: list[str]) -> tuple[int, int, int]:
    """Sizes of the input sections of ``objects`` that the link kept (GNU ld map file)."""
    body = map_text.split("Linker script and memory map", 1)[-1]
    text = data = bss = 0
    pending = None
    for line in body.splitlines():
        m = re.match(r"^ (\.\S+|COMMON)\s*$", line)
        if m:
            pending = m.group(1)
            continue
        m = re.match(r"^ (\.\S+|COMMON)?\s+0x[0-9a-f]+\s+0x([0-9a-f]+)\s+(\S+)$", line)
        if m:
            section = m.group(1) or pending
            pending = None
            if section is None or not any(m.group(3).endswith(o) for o in objects):
                continue
            size = int(m.group(2), 16)
            if section.startswith((".text", ".rodata")):
                text += size
            elif section.startswith(".data"):
                data += size
            elif section.startswith((".bss", "COMMON")):
                bss += size
        else:
            pending = None
    return text, data, bss


def cross_build(directory: str | Path, target: str, out_dir: str | Path, real: str | None = None) -> CrossBuild:
    """Compile and link the replay image of ``directory`` for ``target`` into ``out_dir``.

    ``real``: the precision (default: the target's, float on the M4F and double on the M7).
    Raises :class:`BuildError` if a tool is missing or the compiler warns."""
    missing = missing_tools()
    if missing:
        raise BuildError(f"cannot cross-compile: {', '.join(missing)} not found (Debian: apt-get install "
                         "gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm; see .ci/setup-system)")
    t = _target(target)
    d = Path(directory).resolve()
    m = read_manifest(d)
    real = real or t.real
    name = m["name"]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    flags = [*STRICT_CFLAGS, *t.cpu_flags, f"-D{name.upper()}_REAL={real}", "-ffunction-sections", "-fdata-sections"]
    objects = []
    for src in m["files"]["sources"] + [m["files"].get("target", f"{name}_target.c")]:
        obj = out / (Path(src).stem + f".{t.name}.{real}.o")
        _run([CROSS_CC, *flags, "-c", str(d / src), "-o", str(obj)], "cross-compiling " + src)
        objects.append(obj)
    startup = out / "mps2_startup.o"
    _run([CROSS_CC, *t.cpu_flags, "-O2", "-c", str(_support_file("mps2_startup.c")), "-o", str(startup)],
         "compiling the start-up code")
    elf = out / f"{name}.{t.name}.{real}.elf"
    map_file = elf.with_suffix(".map")
    _run([CROSS_CC, *t.cpu_flags, "--specs=rdimon.specs", "-T", str(_support_file("mps2.ld")),
          "-Wl,--gc-sections", f"-Wl,-Map={map_file}", str(startup), *map(str, objects), "-lm", "-o", str(elf)],
         "linking the replay image")
    controller_objects = [o.name for o in objects[:len(m["files"]["sources"])]]
    text, data, bss = _kept_sizes(map_file.read_text(), controller_objects)
    exported = []
    for obj in objects[:len(m["files"]["sources"])]:
        nm = subprocess.run(["arm-none-eabi-nm", "-g", "--defined-only", str(obj)], capture_output=True, text=True,
                            check=True).stdout
        exported += [line.split()[-1] for line in nm.splitlines() if line.strip() and not line.endswith(":")]
    return CrossBuild(t, real, elf, text, data, bss, tuple(sorted(exported)))


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or proc.stderr.strip():
        raise BuildError(f"{what}: {' '.join(cmd)} failed:\n{proc.stderr[-4000:]}")


@dataclass(frozen=True)
class Replay:
    """One run of the replay image: per sample ``voltage`` (V), ``instructions`` and ``fault``
    bits; ``state_bytes`` (sizeof the state struct on the target) and ``stack_bytes`` (the step's
    stack high-water mark)."""

    voltage: np.ndarray
    instructions: np.ndarray
    fault: np.ndarray
    state_bytes: int
    stack_bytes: int
    ticks_per_instruction: float

    def figures(self) -> dict:
        return {"instructions_per_step_max": int(self.instructions.max()),
                "instructions_per_step_median": int(np.median(self.instructions)),
                "state_bytes": self.state_bytes, "stack_bytes": self.stack_bytes}


def replay(build: CrossBuild, raw: np.ndarray, timeout_s: float = 600.0) -> Replay:
    """Run ``build`` on qemu over raw measurements ``raw`` (n_inputs x N, SI units)."""
    raw = np.asarray(raw, dtype=float)
    with tempfile.TemporaryDirectory() as tmp:
        inp, outp = Path(tmp) / "raw.bin", Path(tmp) / "out.bin"
        np.ascontiguousarray(raw.T, dtype="<f8").tofile(inp)
        cmd = [QEMU, "-M", build.target.machine, "-nographic", "-monitor", "none", "-serial", "none",
               "-icount", f"shift={ICOUNT_SHIFT}",
               "-semihosting-config", f"enable=on,target=native,arg=target,arg={inp},arg={outp}",
               "-kernel", str(build.elf)]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise BuildError(f"{build.elf.name}: qemu did not finish within {timeout_s:g} s") from None
        if proc.returncode != 0:
            raise BuildError(f"{build.elf.name} on {build.target.machine} failed (exit {proc.returncode}):\n"
                             f"{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
        info = json.loads(proc.stdout.strip().splitlines()[-1])
        rec = np.fromfile(outp, dtype=np.dtype([("v", "<f8"), ("ticks", "<u4"), ("fault", "<u4")]))
    if rec.size != raw.shape[1]:
        raise BuildError(f"{build.elf.name}: {rec.size} samples written, {raw.shape[1]} expected")
    per_instruction = (info["calibration_ticks"] - info["empty_ticks"]) / info["calibration_instructions"]
    instructions = np.round((rec["ticks"].astype(float) - info["empty_ticks"]) / per_instruction).astype(np.int64)
    return Replay(rec["v"].copy(), instructions, rec["fault"].astype(int), int(info["state_bytes"]),
                  int(info["stack_bytes"]), float(per_instruction))
