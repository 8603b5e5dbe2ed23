"""Generic emitter: CasADi Functions and a state layout -> static-memory C99 for a sampled loop.

A :class:`Program` is the description of one controller step:

* ``inputs``: the measurement channels (fields of ``<name>_measurements``, each with an absolute
  range); together they form the buffer ``raw``;
* ``states``: named state blocks with initial values (fields of ``<name>_state``);
* ``calls``: CasADi Functions evaluated in order, their inputs and outputs named buffers: ``raw``,
  a state block (its current value) or any earlier call's output (a temporary);
* ``output``: the buffer holding the command (one entry per damper), saturated to ``output_range``
  (its upper end one number, or one per entry); several entries also fill ``voltages_v[]`` of the
  outputs struct (``voltage_v`` is the first).

A state block ``s`` is committed from the buffer ``s_next`` once every call returned 0 and every
``*_next`` buffer and the output are finite; otherwise the step outputs 0, sets fault bits and
keeps the state. The math is CasADi's code generator output (one ``<name>_casadi.c``), post-
processed so that it compiles with :data:`STRICT_CFLAGS` under gcc and clang in double and in
single precision (float literals and math functions through ``<NAME>_LIT``/``<NAME>_MATH``, the
double-as-boolean idioms made explicit), exports only the entry points the wrapper calls and
carries no date (a design hash instead); calls with a ``kernel`` are hand-written loop C in
``<name>_kernels.c``. The wrapper
(``<name>.c``) holds no mutable static data: the work arrays ``arg``, ``res``, ``iw``, ``w``,
sized from ``sz_arg``/``sz_res``/``sz_iw``/``sz_w`` at generation time, live in the state struct.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from studio.controllers.generated import MANIFEST, MANIFEST_FORMAT, MANIFEST_VERSION, REALS
from studio.errors import StudioInputError

#: the flags the generated controller sources must compile with, warning-free, with gcc and clang
#: in both precisions (-Wdouble-promotion: a float build computes in float only)
#: calls that must not appear in the controller's C (dynamic memory, I/O)
FORBIDDEN_CALLS = ("malloc", "calloc", "realloc", "free", "printf", "fprintf", "sprintf", "snprintf", "puts",
                   "putchar", "fopen", "exit", "abort")
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def c_identifier(text: str) -> str:
    """``text`` as a lower-case C identifier (``passive:4`` -> ``passive_4``)."""
    s = re.sub(r"[^A-Za-z0-9_]", "_", str(text)).strip("_").lower()
    s = re.sub(r"_+", "_", s)
    if not s:
        s = "controller"
    if s[0].isdigit():
        s = "c_" + s
    return s


@dataclass(frozen=True)
class Channel:
    """One measurement channel: a field of ``<name>_measurements``.

    ``limit``: the largest valid absolute value (SI units); beyond it the sample is a fault.
    """

    name: str
    limit: float = math.inf
    doc: str = ""


@dataclass(frozen=True)
class StateBlock:
    """A named part of the state, ``x0`` its initial value (may be empty)."""

    name: str
    x0: np.ndarray
    doc: str = ""

    @property
    def size(self) -> int:
        return int(np.asarray(self.x0).size)


@dataclass(frozen=True)
class Call:
    """Evaluate ``function``: its inputs from the named buffers, its outputs into named buffers
    (``None``: input all zeros / output discarded). ``label`` names the C function
    ``<program>_<label>`` (default: the Function's name).

    ``kernel``: hand-written loop C for the same Function (``{"source", "sz_iw", "sz_w"}``, the
    source one function ``@fn@`` in CasADi's calling convention, ``@real@``/``@MATH@``/``@LIT@``/
    ``@HUGE@`` for the program's type and macros), emitted instead of CasADi's straight-line code; it must
    compute what ``function`` computes (the program's tests compare the two). Optionally
    ``"helpers": {key: Function}``: CasADi Functions generated with the rest (CasADi's calling
    convention) that the kernel calls as ``@helper:key@``; its ``sz_iw``/``sz_w`` include theirs
    (a helper that calls a never-inlined Function needs more: the emitter refuses it)."""

    function: ca.Function
    inputs: tuple
    outputs: tuple
    label: str | None = None
    kernel: dict | None = None


@dataclass(frozen=True)
class Program:
    name: str
    inputs: tuple[Channel, ...]
    states: tuple[StateBlock, ...]
    calls: tuple[Call, ...]
    output: str = "v"
    output_range: tuple = (0.0, 8.0)
    title: str = "generated controller"
    description: tuple[str, ...] = ()
    sample_rate_hz: float = 500.0
    expand: bool = True
    meta: dict = field(default_factory=dict)

    @property
    def n_states(self) -> int:
        return sum(b.size for b in self.states)


@dataclass
class GeneratedCode:
    """What :func:`emit_program` wrote: ``directory``, ``name`` and the ``manifest`` (also in
    ``directory / "codegen.json"``)."""

    directory: Path
    name: str
    manifest: dict

    @property
    def sources(self) -> list[Path]:
        """The controller's C sources (what a board build compiles)."""
        return [self.directory / f for f in self.manifest["files"]["sources"]]

    @property
    def headers(self) -> list[Path]:
        return [self.directory / f for f in self.manifest["files"]["headers"]]


# -- post-processing of CasADi's output ---------------------------------------------------------
_FUNC_DEF = re.compile(r"^(?!typedef\b|struct\b|static\s+const\b|#)([A-Za-z_][\w \t\*]*?\b([A-Za-z_]\w*)\s*"
                       r"\(([^(){};]*)\)\s*)\{", re.M)


def _param_names(params: str) -> list[str]:
    names = []
    for p in params.split(","):
        p = re.sub(r"\[[^\]]*\]", "", p).strip()
        if not p or p == "void" or p == "...":
            continue
        m = re.search(r"([A-Za-z_]\w*)\s*$", p)
        if m:
            names.append(m.group(1))
    return names


def mark_parameters_used(src: str) -> str:
    """Insert ``(void)p;`` for every parameter of every function definition.

    CasADi's generated functions all take ``(arg, res, iw, w, mem)`` and many use only some of
    them, which ``-Wextra`` reports as unused parameters. The casts are no-ops either way."""

    def fix(m: re.Match) -> str:
        if m.group(2) in ("if", "for", "while", "switch", "return", "sizeof"):
            return m.group(0)
        names = _param_names(m.group(3))
        if not names:
            return m.group(0)
        return m.group(0) + "\n  " + " ".join(f"(void){n};" for n in names)

    return _FUNC_DEF.sub(fix, src)


def _use_wrapper_types(src: str, name: str) -> str:
    """Make CasADi's ``casadi_real`` the program's real type (chosen at build time)."""
    default = "#ifndef casadi_real\n#define casadi_real double\n#endif"
    if default not in src:
        raise RuntimeError("unexpected CasADi output: no default casadi_real block")
    return src.replace(default, f'#include "{name}.h"\n#ifndef casadi_real\n#define casadi_real {name}_real\n#endif', 1)


#: C99 <math.h> functions CasADi's output may call; a float build calls their ``f`` variants
MATH_FUNCTIONS = ("fabs", "fmax", "fmin", "exp", "log", "sqrt", "sin", "cos", "tan", "asin", "acos", "atan", "atan2",
                  "sinh", "cosh", "tanh", "asinh", "acosh", "atanh", "pow", "floor", "ceil", "fmod", "erf", "erfc",
                  "log1p", "expm1", "log10", "copysign", "round", "trunc", "hypot", "cbrt", "remainder")
#: the per-Function API CasADi exports besides the evaluation itself (unused by the wrapper)
_EXPORT_SUFFIXES = ("checkout", "release", "incref", "decref", "n_in", "n_out", "default_in", "name_in", "name_out",
                    "sparsity_in", "sparsity_out", "work", "work_bytes", "alloc_mem", "init_mem", "free_mem")
_TOP_DEF = re.compile(r"^(?!static\b)(?:const\s+)?[A-Za-z_][\w]*\*?\s+\*?([A-Za-z_]\w*)\s*\([^;{]*\)\s*\{", re.M)
_FLOAT_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])")
#: integer-to-real conversions in CasADi's runtime helpers, made explicit
_RUNTIME_FIXES = (("((x-g0)*(ng-1)/dg)", "((x-g0)*(casadi_real)(ng-1)/dg)"),
                  ("#define casadi_inf INFINITY", "#define casadi_inf ((casadi_real)INFINITY)"))
_COMMENT_OR_STRING = re.compile(r'/\*.*?\*/|"(?:\\.|[^"\\])*"', re.S)


def _code_parts(src: str, fix) -> str:
    """Apply ``fix`` to the code of ``src``, leaving comments and string literals alone."""
    out, pos = [], 0
    for m in _COMMENT_OR_STRING.finditer(src):
        out.append(fix(src[pos:m.start()]))
        out.append(m.group(0))
        pos = m.end()
    out.append(fix(src[pos:]))
    return "".join(out)


def _body_end(src: str, open_brace: int) -> int:
    depth = 0
    for i in range(open_brace, len(src)):
        c = src[i]
        if c == "{":
            depth += 1
        elif c == "}":
            depth -= 1
            if depth == 0:
                return i + 1
    raise RuntimeError("unbalanced braces in CasADi output")


def strip_unused_exports(src: str, keep: set[str]) -> str:
    """Remove the top-level non-static functions of CasADi's file that are not in ``keep``
    (``checkout``, ``n_in``, ``sparsity_out`` ... and ``casadi_version``), make its runtime
    helpers (``casadi_fmax``, ``casadi_interpn`` ...) static, and drop the constant arrays no
    code uses any more: the object then exports only the entry points the wrapper calls."""
    pieces, pos = [], 0
    for m in _TOP_DEF.finditer(src):
        if m.start() < pos:
            continue
        fname = m.group(1)
        end = _body_end(src, m.end() - 1)
        if fname in keep:
            continue
        if fname.startswith("casadi_"):  # runtime helper: keep, file-local
            pieces.append(src[pos:m.start()] + "static " + src[m.start():end])
            pos = end
        else:
            pieces.append(src[pos:m.start()])
            pos = end
            while pos < len(src) and src[pos] == "\n":
                pos += 1
    pieces.append(src[pos:])
    out = "".join(pieces)
    removed = True
    while removed:  # file-local functions nothing calls any more (helpers of what was removed)
        removed = False
        for m in re.finditer(r"^static [^\n;=]*?\b(casadi_\w+)\s*\([^;{]*\)\s*\{", out, re.M):
            if len(re.findall(rf"\b{m.group(1)}\b", out)) <= 2:  # its #define and its definition
                end = _body_end(out, m.end() - 1)
                while end < len(out) and out[end] == "\n":
                    end += 1
                out = out[:m.start()] + out[end:]
                removed = True
                break
    for m in list(re.finditer(r"^static const casadi_(?:int|real) (casadi_\w+)\[\d+\] = [^;]*;\n", out, re.M)):
        name = m.group(1)
        if len(re.findall(rf"\b{name}\b", out)) == 2:  # its #define and its definition only
            out = out.replace(m.group(0), "", 1)
    return out


def single_precision_clean(src: str, name: str) -> str:
    """Make CasADi's C precision-generic: floating literals through ``<NAME>_LIT`` (``x`` or
    ``xf``), math calls through ``<NAME>_MATH`` (``exp`` or ``expf``), and the double-as-boolean
    idioms (``a=(!a)``, ``a?b:0``, ``a=(a<b)``) written with explicit comparisons and casts, so
    that ``-Wconversion -Wdouble-promotion`` pass with gcc and clang in both precisions."""
    NAME = name.upper()
    math = re.compile(r"(?<![\w.])(" + "|".join(MATH_FUNCTIONS) + r")\s*\(")

    def fix(code: str) -> str:
        for before, after in _RUNTIME_FIXES:
            code = code.replace(before, after)
        code = _FLOAT_LITERAL.sub(lambda m: f"{NAME}_LIT({m.group(1)})", code)
        code = math.sub(lambda m: f"{NAME}_MATH({m.group(1)})(", code)
        # a=(!b): logical not of a real, stored as a real
        code = re.sub(r"=\(!(a\d+)\);", r"=(\1==0 ? (casadi_real)1 : (casadi_real)0);", code)
        # a=(b OP c) with a comparison or logic operator: an int stored as a real
        code = re.sub(r"=\((a\d+)(<=|>=|==|!=|<|>)(a\d+)\);", r"=(\1\2\3 ? (casadi_real)1 : (casadi_real)0);", code)
        code = re.sub(r"=\((a\d+)(&&|\|\|)(a\d+)\);", r"=((\1!=0)\2(\3!=0) ? (casadi_real)1 : (casadi_real)0);",
                      code)
        # a?b:0 on a real condition
        code = re.sub(r"\((a\d+)\?(a\d+):0\)", r"(\1!=0 ? \2 : 0)", code)
        return code

    return _code_parts(src, fix)


def forbidden_calls(src: str) -> list[str]:
    """Names of :data:`FORBIDDEN_CALLS` called in ``src`` (comments and strings ignored)."""
    code = re.sub(r"/\*.*?\*/", "", src, flags=re.S)
    code = re.sub(r'"(\\.|[^"\\])*"', '""', code)
    return sorted({f for f in FORBIDDEN_CALLS if re.search(rf"\b{f}\s*\(", code)})


# -- emission -----------------------------------------------------------------------------------
def _template(name: str) -> str:
    return (resources.files("studio.codegen") / "templates" / name).read_text()


def _render(text: str, values: dict[str, str]) -> str:
    for k, v in values.items():
        text = text.replace(f"@{k}@", str(v))
    left = sorted(set(re.findall(r"@([A-Za-z_]+)@", text)) - {"design_hash"})  # filled in once all is rendered
    if left:
        raise RuntimeError(f"unrendered template keys: {left}")
    return text


def _c_number(x: float, NAME: str) -> str:
    """``x`` as a C constant of the program's real type (``<NAME>_LIT(...)``, ``<NAME>_HUGE``)."""
    if math.isinf(x):
        return f"{NAME}_HUGE" if x > 0 else f"-{NAME}_HUGE"
    text = repr(float(x))
    if "e" not in text and "." not in text:
        text += ".0"
    return f"{NAME}_LIT({text})"


def _c_array(values, NAME: str, per_line: int = 4) -> str:
    vals = [_c_number(v, NAME) for v in np.asarray(values, dtype=float).ravel()]
    lines = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    return "{\n  " + ",\n  ".join(lines) + "\n}"


#: CMake toolchain files written beside the sources (arm-none-eabi-gcc, Cortex-M4F and Cortex-M7)
TOOLCHAIN_FILES = ("cmake/arm-none-eabi.cmake",)


def _casadi_header(name: str, funs, casadi_h: str) -> str:
    """Prototypes of the entry points the wrapper calls, and their work sizes."""
    NAME = name.upper()
    lines = [f"/* {name}_casadi.h: entry points of {name}_casadi.c (generated by studio; do not edit). */",
             f"#ifndef {NAME}_CASADI_H", f"#define {NAME}_CASADI_H", "", f'#include "{name}.h"', "",
             "#ifndef casadi_real", f"#define casadi_real {name}_real", "#endif",
             "#ifndef casadi_int", "#define casadi_int int", "#endif", ""]
    for f in funs:
        lines.append(f"int {f.name()}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, "
                     "int mem);")
        for key in ("arg", "res", "iw", "w"):
            m = re.search(rf"#define {re.escape(f.name())}_SZ_{key.upper()} (\d+)", casadi_h)
            lines.append(f"#define {f.name()}_SZ_{key.upper()} {int(m.group(1)) if m else int(getattr(f, f'sz_{key}')())}")
    lines += ["", f"#endif /* {NAME}_CASADI_H */", ""]
    return "\n".join(lines)


def _target_files(common: dict, design_hash: str) -> dict[str, str]:
    """The embedded build files: the CMake toolchain file and the bare-metal replay harness."""
    values = {**common, "design_hash": design_hash}
    return {"cmake/arm-none-eabi.cmake": _render(_template("arm-none-eabi.cmake"), values),
            f"{common['name']}_target.c": _render(_template("target.c"), values)}


def _renamed(fun: ca.Function, new_name: str, expand: bool) -> ca.Function:
    """A copy of ``fun`` called ``new_name`` (so two controllers link into one program); MX
    Functions are expanded to SX where possible (faster straight-line C)."""
    if not fun.is_a("SXFunction") and expand:
        try:
            fun = fun.expand()
        except RuntimeError:
            pass
    if fun.is_a("SXFunction"):
        ins = fun.sx_in()
    else:
        ins = [ca.MX.sym(fun.name_in(i), fun.sparsity_in(i)) for i in range(fun.n_in())]
    return ca.Function(new_name, ins, fun.call(ins), fun.name_in(), fun.name_out())


def _check_program(p: Program) -> dict[str, int]:
    """Validate names and sizes; returns the size of every buffer."""
    where = f"codegen program {p.name!r}"
    if not _IDENT.match(p.name):
        raise StudioInputError(f"{where}: name must be a C identifier")
    sizes: dict[str, int] = {"raw": len(p.inputs)}
    if not p.inputs:
        raise StudioInputError(f"{where}: no input channels")
    for ch in p.inputs:
        if not _IDENT.match(ch.name):
            raise StudioInputError(f"{where}: input channel {ch.name!r} is not a C identifier")
        if not (ch.limit > 0):
            raise StudioInputError(f"{where}: input channel {ch.name!r} has limit {ch.limit!r}; must be > 0")
    for b in p.states:
        if not _IDENT.match(b.name) or b.name in sizes:
            raise StudioInputError(f"{where}: state block name {b.name!r} is not a new C identifier")
        if not np.all(np.isfinite(np.asarray(b.x0, dtype=float))):
            raise StudioInputError(f"{where}: state block {b.name!r} has a non-finite initial value")
        sizes[b.name] = b.size
    state_names = {b.name for b in p.states}
    for i, c in enumerate(p.calls):
        f = c.function
        cw = f"{where}, call {i} ({f.name()})"
        if len(c.inputs) != f.n_in() or len(c.outputs) != f.n_out():
            raise StudioInputError(f"{cw}: {len(c.inputs)} inputs and {len(c.outputs)} outputs named, the Function "
                                   f"has {f.n_in()} and {f.n_out()}")
        for j, b in enumerate(c.inputs):
            sp = f.sparsity_in(j)
            if not (sp.is_dense() and sp.size2() == 1 or sp.numel() == 0):
                raise StudioInputError(f"{cw}: input {j} must be a dense column vector, got {sp.size1()}x{sp.size2()}")
            if b is None:
                continue
            if b not in sizes:
                raise StudioInputError(f"{cw}: input {j} reads buffer {b!r}, which nothing has written yet")
            if sizes[b] != sp.numel():
                raise StudioInputError(f"{cw}: input {j} ({f.name_in(j)}) has {sp.numel()} entries, buffer {b!r} "
                                       f"has {sizes[b]}")
        for j, b in enumerate(c.outputs):
            sp = f.sparsity_out(j)
            if not (sp.is_dense() and sp.size2() == 1 or sp.numel() == 0):
                raise StudioInputError(f"{cw}: output {j} must be a dense column vector, got {sp.size1()}x{sp.size2()}")
            if b is None:
                continue
            if not _IDENT.match(b) or b == "raw" or b in state_names:
                raise StudioInputError(f"{cw}: output {j} writes buffer {b!r}: must be a new C identifier "
                                       f"(write state block s through 's_next')")
            if b in sizes and sizes[b] != sp.numel():
                raise StudioInputError(f"{cw}: output {j} has {sp.numel()} entries, buffer {b!r} has {sizes[b]}")
            sizes[b] = sp.numel()
    for b in p.states:
        if b.size and f"{b.name}_next" not in sizes:
            raise StudioInputError(f"{where}: no call writes {b.name}_next, the update of state block {b.name!r}")
        if b.size and sizes[f"{b.name}_next"] != b.size:
            raise StudioInputError(f"{where}: {b.name}_next has {sizes[f'{b.name}_next']} entries, state block "
                                   f"{b.name!r} has {b.size}")
    k = sizes.get(p.output, 0)
    if k < 1:
        raise StudioInputError(f"{where}: output buffer {p.output!r} must be written by a call and have an entry")
    lo, hi = p.output_range
    his = np.atleast_1d(np.asarray(hi, dtype=float))
    if his.size not in (1, k):
        raise StudioInputError(f"{where}: output_range has {his.size} upper ends, the output {k} entries")
    if not (np.isfinite(lo) and np.all(np.isfinite(his)) and lo <= 0.0 and np.all(his >= 0.0)):
        raise StudioInputError(f"{where}: output_range {p.output_range} must be finite and contain 0 (the safe value)")
    return sizes


def _output_code(p: Program, sizes: dict, name: str, NAME: str) -> dict[str, str]:
    """The C of a command with several entries: the ``voltages_v`` field and its saturated store
    (empty for one entry: the template's ``voltage_v`` alone)."""
    k = sizes[p.output]
    if k == 1:
        return {"extra_output_fields": "", "extra_output_store": "", "output_constants": ""}
    his = np.broadcast_to(np.atleast_1d(np.asarray(p.output_range[1], dtype=float)), (k,))
    field = (f"  {name}_real voltages_v[{k}]; /* every damper's command (V), each within [{NAME}_V_MIN, its "
             f"{name}_v_max]; 0 on a fault */")
    store = "\n".join([
        f"  for (i = 0; i < {k}; ++i) {{",
        f"    {name}_real vi = fault == 0u ? st->work.{p.output}[i] : {NAME}_LIT(0.0);",
        f"    if (vi < {NAME}_V_MIN) vi = {NAME}_V_MIN;",
        f"    if (vi > {name}_v_max[i]) vi = {name}_v_max[i];",
        "    out->voltages_v[i] = vi;",
        "  }",
        "  out->voltage_v = out->voltages_v[0];"])
    const = f"static const {name}_real {name}_v_max[{k}] = {_c_array(his, NAME)};"
    return {"extra_output_fields": "\n" + field, "extra_output_store": "\n" + store, "output_constants": "\n" + const}


def emit_program(program: Program, out_dir: str | Path, real: str = "double", strict: bool = True) -> GeneratedCode:
    """Write the C of ``program`` into ``out_dir``: ``<name>.h``, ``<name>.c``, ``<name>_casadi.c/.h``,
    ``<name>_kernels.c`` (if a call has a kernel), ``<name>_main.c`` (CSV example),
    ``<name>_bench.c`` (timing), ``<name>_target.c`` (bare-metal replay), ``Makefile``,
    ``CMakeLists.txt``, ``cmake/arm-none-eabi.cmake`` and the manifest ``codegen.json``.

    Parameters
    ----------
    real : the default floating-point type, ``"double"`` or ``"float"`` (``-D<NAME>_REAL=...``
        overrides it at build time)
    strict : raise :class:`StudioInputError` if CasADi's output calls malloc, printf or the like
    """
    if real not in REALS:
        raise StudioInputError(f"real must be one of {REALS}, got {real!r}")
    p = program
    sizes = _check_program(p)
    name, NAME = p.name, p.name.upper()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    # 1. the math: every call's Function, renamed, in one CasADi-generated file
    funs, labels = [], []
    for i, c in enumerate(p.calls):
        label = c_identifier(c.label or c.function.name())
        if label in labels:
            label = f"{label}_{i}"
        labels.append(label)
        funs.append(c.function if c.kernel else _renamed(c.function, f"{name}_{label}", p.expand))
    kernels = [(c, f"{name}_{label}") for c, label in zip(p.calls, labels) if c.kernel]
    entry = {id(c): (f"{name}_{label}" if c.kernel else f.name()) for c, f, label in zip(p.calls, funs, labels)}
    helpers = {}  # (call index, key) -> renamed Function that a kernel calls
    for i, c in enumerate(p.calls):
        for key, hf in ((c.kernel or {}).get("helpers") or {}).items():
            helpers[i, key] = _renamed(hf, f"{name}_{labels[i]}_{c_identifier(key)}", p.expand)
            if any(getattr(helpers[i, key], f"sz_{k}")() > getattr(hf, f"sz_{k}")() for k in ("arg", "res", "iw", "w")):
                raise RuntimeError(f"codegen {name}: helper {key!r} of call {labels[i]} needs more work memory "
                                   "than its kernel was sized for")
    casadi_funs = [f for c, f in zip(p.calls, funs) if not c.kernel] + list(helpers.values())
    casadi_c = f"{name}_casadi.c"
    gen = ca.CodeGenerator(casadi_c, {"with_header": True, "casadi_real": "double", "casadi_int": "int",
                                      "prefix": f"{name}_", "with_export": False, "main": False, "with_mem": False})
    for f in casadi_funs:
        gen.add(f)
    gen.generate(str(out) + "/")
    src_c = mark_parameters_used(_use_wrapper_types((out / casadi_c).read_text(), name))
    src_c = single_precision_clean(strip_unused_exports(src_c, {f.name() for f in casadi_funs}), name)
    src_h = (out / f"{name}_casadi.h").read_text()
    bad = forbidden_calls(src_c)
    if not bad:  # CasADi's QP templates include stdio.h whether or not they print
        src_c = src_c.replace("#include <stdio.h>\n", "#include <stddef.h>\n")
    if bad and strict:
        raise StudioInputError(f"codegen {name}: CasADi's code for {', '.join(f.name() for f in casadi_funs)} calls "
                               f"{', '.join(bad)} (not allowed in a real-time controller)")
    (out / casadi_c).write_text(src_c)

    # work sizes of the generated C (its ``<fn>_SZ_*`` macros): SX temporaries are locals there,
    # so these can be smaller than the Function's own sz_w; the Function's are the fallback
    sz = {}
    for key in ("arg", "res", "iw", "w"):
        vals = []
        for f in casadi_funs:
            m = re.search(rf"#define {re.escape(f.name())}_SZ_{key.upper()} (\d+)", src_h)
            vals.append(int(m.group(1)) if m else int(getattr(f, f"sz_{key}")()))
        for c, _ in kernels:
            vals.append({"arg": c.function.n_in(), "res": c.function.n_out(), "iw": int(c.kernel["sz_iw"]),
                         "w": int(c.kernel["sz_w"])}[key])
        sz[key] = max(vals + [1])
    sz_arg, sz_res, sz_iw, sz_w = sz["arg"], sz["res"], sz["iw"], sz["w"]
    header_c = _casadi_header(name, casadi_funs, src_h)
    if kernels:
        protos = "\n".join(f"int {fn}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, "
                           "int mem);" for _, fn in kernels)
        header_c = header_c.replace(f"\n#endif /* {NAME}_CASADI_H */", f"\n{protos}\n\n#endif /* {NAME}_CASADI_H */")
        kernel_c = [f"/* {name}_kernels.c: loop C for pieces of {name}'s step (generated by studio; do not edit).",
                    " * Each function computes what the CasADi Function it replaces computes. */",
                    "#include <math.h>", "", f'#include "{name}_casadi.h"', ""]
        for c, fn in kernels:
            ksrc = c.kernel["source"]
            for (i, key), hf in helpers.items():
                if p.calls[i] is c:
                    ksrc = ksrc.replace(f"@helper:{key}@", hf.name())
            kernel_c.append(ksrc.replace("@fn@", fn).replace("@real@", f"{name}_real")
                            .replace("@MATH@", f"{NAME}_MATH").replace("@LIT@", f"{NAME}_LIT")
                            .replace("@HUGE@", f"{NAME}_HUGE"))
        kernel_text = mark_parameters_used("\n".join(kernel_c))
        if forbidden_calls(kernel_text):
            raise RuntimeError(f"codegen {name}: a kernel calls {forbidden_calls(kernel_text)}")
        (out / f"{name}_kernels.c").write_text(kernel_text)
    else:
        kernel_text = ""
    (out / f"{name}_casadi.h").write_text(header_c)

    # 2. the wrapper
    state_names = {b.name for b in p.states}
    temps = [b for b in sizes if b not in state_names and b != "raw"]
    state_fields = "\n".join(f"  {name}_real {b.name}[{b.size}];{(' /* ' + b.doc + ' */') if b.doc else ''}"
                             for b in p.states if b.size)
    work_fields = [f"    {name}_real raw[{len(p.inputs)}];"]
    work_fields += [f"    {name}_real {t}[{sizes[t]}];" for t in temps if sizes[t]]
    work_fields += [f"    const {name}_real* arg[{sz_arg}];", f"    {name}_real* res[{sz_res}];",
                    f"    int iw[{sz_iw}];", f"    {name}_real w[{sz_w}];"]
    meas_fields = "\n".join(f"  {name}_real {ch.name};{(' /* ' + ch.doc + ' */') if ch.doc else ''}"
                            for ch in p.inputs)

    def buf(b):
        if b is None or sizes.get(b, 0) == 0:
            return "0"
        return f"st->{b}" if b in state_names else f"st->work.{b}"

    constants = [f"static const {name}_real {name}_input_limit[{len(p.inputs)}] = "
                 + _c_array([ch.limit for ch in p.inputs], NAME) + ";"]
    init = []
    for b in p.states:
        if b.size:
            constants.append(f"static const {name}_real {name}_x0_{b.name}[{b.size}] = {_c_array(b.x0, NAME)};")
            init.append(f"  {name}_copy(st->{b.name}, {name}_x0_{b.name}, {b.size});")
    calls = []
    for c, f, label in zip(p.calls, funs, labels):
        lines = [f"  if (fault == 0u) {{ /* {label}: {entry[id(c)]}({', '.join(str(b) for b in c.inputs)}) -> "
                 f"({', '.join(str(b) for b in c.outputs)}) */"]
        for j, b in enumerate(c.inputs):
            lines.append(f"    st->work.arg[{j}] = {buf(b)};")
        for j, b in enumerate(c.outputs):
            lines.append(f"    st->work.res[{j}] = {buf(b)};")
        lines.append(f"    if ({entry[id(c)]}(st->work.arg, st->work.res, st->work.iw, st->work.w, 0) != 0) "
                     f"fault |= {NAME}_FAULT_EVAL;")
        lines.append("  }")
        calls.append("\n".join(lines))
    checked = [f"{b.name}_next" for b in p.states if b.size] + [p.output]
    finite = "\n".join(f"    if (!{name}_all_finite(st->work.{b}, {sizes[b]})) fault |= {NAME}_FAULT_NUMERIC;"
                       for b in checked)
    commit = "\n".join(f"    {name}_copy(st->{b.name}, st->work.{b.name}_next, {b.size});" for b in p.states if b.size)
    get_state, off = [], 0
    for b in p.states:
        if b.size:
            get_state.append(f"  {name}_copy(x + {off}, st->{b.name}, {b.size});")
            off += b.size
    if not get_state:
        get_state = ["  (void)st;", "  (void)x;"]
    read_inputs = "\n".join(f"  st->work.raw[{i}] = m->{ch.name};" for i, ch in enumerate(p.inputs))

    from studio import __version__

    lo = float(p.output_range[0])
    his = np.atleast_1d(np.asarray(p.output_range[1], dtype=float))
    hi = float(np.max(his))
    outputs = _output_code(p, sizes, name, NAME)
    common = {"name": name, "NAME": NAME, "real": real, "studio_version": __version__,
              "casadi_version": ca.__version__, "design_hash": "@design_hash@",
              "sample_rate_hz": repr(float(p.sample_rate_hz)), "v_lo": _c_number(lo, NAME), "v_hi": _c_number(hi, NAME),
              "v_lo_text": repr(lo), "v_hi_text": repr(hi),
              "n_states": str(p.n_states), "n_inputs": str(len(p.inputs)),
              "csv_columns": ",".join(ch.name for ch in p.inputs), "title": p.title,
              "sources": " ".join([f"{name}.c", casadi_c] + ([f"{name}_kernels.c"] if kernels else []))}
    desc = "\n".join(f" * {line}".rstrip() for line in p.description) or " *"
    header = _render(_template("header.h"), {**common, "description": desc, "measurement_fields": meas_fields,
                                             "state_fields": state_fields or f"  char {name}_no_state; /* no state */",
                                             "work_fields": "\n".join(work_fields),
                                             "extra_output_fields": outputs["extra_output_fields"]})
    source = _render(_template("source.c"), {**common, "constants": "\n".join(constants) + outputs["output_constants"],
                                             "extra_output_store": outputs["extra_output_store"],
                                             "init_body": "\n".join(init)
                                             or "  (void)st;", "read_inputs": read_inputs, "calls": "\n".join(calls),
                                             "finite_checks": finite, "commit": commit or "    /* no state */",
                                             "output": p.output, "get_state": "\n".join(get_state)})
    assign_main = "\n".join(f"    m.{ch.name} = ({name}_real)values[{i}];" for i, ch in enumerate(p.inputs))
    assign_bench = "\n".join(f"      m.{ch.name} = ({name}_real)raw[k * {len(p.inputs)} + {i}];"
                             for i, ch in enumerate(p.inputs))
    assign_target = "\n".join(f"    m.{ch.name} = ({name}_real)raw[k * {len(p.inputs)} + {i}];"
                              for i, ch in enumerate(p.inputs))
    common["assign_fields"] = assign_target
    files = {
        f"{name}.h": header,
        f"{name}.c": source,
        f"{name}_main.c": _render(_template("main.c"), {**common, "assign_fields": assign_main}),
        f"{name}_bench.c": _render(_template("bench.c"), {**common, "assign_fields": assign_bench}),
        "Makefile": _render(_template("Makefile"), common),
        "CMakeLists.txt": _render(_template("CMakeLists.txt"), common),
    }
    # the design hash: SHA-256 of the controller's code (comments aside), so two files with the same
    # hash compute the same step; no date or path enters the files, so regenerating is byte-identical
    digest = hashlib.sha256()
    for text in (src_c, kernel_text, files[f"{name}.c"], files[f"{name}.h"]):
        digest.update(re.sub(r"/\*.*?\*/", "", text, flags=re.S).encode())
    design_hash = digest.hexdigest()
    files = {k: v.replace("@design_hash@", design_hash) for k, v in files.items()}
    files.update(_target_files(common, design_hash))
    for fname, text in files.items():
        (out / fname).parent.mkdir(parents=True, exist_ok=True)
        (out / fname).write_text(text)
    if forbidden_calls(source) and strict:
        raise RuntimeError(f"codegen {name}: the wrapper calls {forbidden_calls(source)}")

    offsets, off = {}, 0
    for b in p.states:
        offsets[b.name] = [off, off + b.size]
        off += b.size
    manifest = {
        "format": MANIFEST_FORMAT, "format_version": MANIFEST_VERSION, "name": name, "title": p.title,
        "real": real, "studio_version": __version__, "casadi_version": ca.__version__, "design_hash": design_hash,
        "files": {"headers": [f"{name}.h", f"{name}_casadi.h"],
                  "sources": [f"{name}.c", casadi_c] + ([f"{name}_kernels.c"] if kernels else []),
                  "example": f"{name}_main.c", "bench": f"{name}_bench.c", "target": f"{name}_target.c",
                  "build": ["Makefile", "CMakeLists.txt", *TOOLCHAIN_FILES]},
        "inputs": [{"name": ch.name, "limit": ch.limit if math.isfinite(ch.limit) else None, "doc": ch.doc}
                   for ch in p.inputs],
        "states": [{"name": b.name, "size": b.size, "slice": offsets[b.name], "doc": b.doc} for b in p.states],
        "n_states": p.n_states, "output": p.output, "n_outputs": int(sizes[p.output]),
        "output_range": [lo, hi if his.size == 1 else his.tolist()], "sample_rate_hz": float(p.sample_rate_hz),
        "functions": [{"name": entry[id(c)], "label": lb, "class": "kernel" if c.kernel else f.class_name(),
                       "sz_arg": f.sz_arg(), "sz_res": f.sz_res(), "sz_iw": f.sz_iw(), "sz_w": f.sz_w(),
                       "n_nodes": int(f.n_nodes())}
                      for c, f, lb in zip(p.calls, funs, labels)],
        "work": {"sz_arg": sz_arg, "sz_res": sz_res, "sz_iw": sz_iw, "sz_w": sz_w,
                 "temporaries": {t: sizes[t] for t in temps}},
        "casadi_uses_stdio": "<stdio.h>" in src_c,
        "meta": p.meta,
    }
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return GeneratedCode(out, name, manifest)
