"""C code generation for the 500 Hz loop: self-contained, static-memory controllers.

For any :class:`~studio.controllers.base.CasadiController`::

    code = generate(controller, problem, "out/c")     # C99 sources, Makefile, CMakeLists.txt, main
    ctl = GeneratedController("out/c")                 # compiled with the strict flags, via ctypes
    simulate(problem, motion, ctl)                     # the generated C in the loop

The generated step is the problem's sensor filters and velocity estimator, the controller's
CasADi step (or its ``codegen_pieces``, some with loop C kernels), saturation to ``[0, v_max]``
and a fault check (NaN, inf or out-of-range raw readings -> 0 V, fault flag, state kept). The
C builds warning-free with gcc and clang in double and in true single precision, exports only
its entry points, carries a design hash and regenerates byte for byte. The pieces:

* :mod:`studio.codegen.core`: the generic emitter (:class:`Program` of CasADi Functions and
  state blocks -> C), for controllers built from more than one Function;
* :mod:`studio.codegen.controller`: the controller program, its Python twin
  :class:`ReferenceController`, :class:`SafetyLimits`, controller files
  (:func:`save_controller`, :func:`load_controller`);
* :mod:`studio.codegen.build`: :func:`measure`, :func:`time_step`, ``callgrind_instructions``
  (x86 instructions per step); the shared-library :func:`build` and :class:`GeneratedController`
  come from :mod:`studio.controllers.generated`, the runtime half;
* :mod:`studio.codegen.embedded`: cross builds for Cortex-M4F (float) and Cortex-M7 (double)
  and instruction-counted replays on qemu (``docs/embedded.md``);

:func:`load_generated` (from :mod:`studio.controllers.generated`) is the controller kind
``c:DIR`` (a directory written by :func:`generate`).
"""

from studio.codegen.build import SizeReport, build_program, measure, time_step
from studio.codegen.controller import (FAULT_EVAL, FAULT_NONFINITE, FAULT_NUMERIC, FAULT_RANGE, ReferenceController,
                                       SafetyLimits, controller_program, generate, load_controller,
                                       read_controller_file, save_controller)
from studio.codegen.core import Call, Channel, GeneratedCode, Program, StateBlock, emit_program
from studio.controllers.generated import (STRICT_CFLAGS, BuildError, GeneratedController, build, load_generated,
                                          read_manifest)


__all__ = ["BuildError", "Call", "Channel", "FAULT_EVAL", "FAULT_NONFINITE", "FAULT_NUMERIC",
           "FAULT_RANGE", "GeneratedCode", "GeneratedController", "Program", "ReferenceController", "STRICT_CFLAGS",
           "SafetyLimits", "SizeReport", "StateBlock", "build", "build_program", "controller_program",
           "emit_program", "generate", "load_controller", "load_generated", "measure", "read_controller_file", "read_manifest",
           "time_step",
           "save_controller"]
