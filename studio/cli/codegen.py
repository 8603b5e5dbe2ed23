"""``studio codegen``: C99 for the 500 Hz loop from a controller file or a controller spec."""

from __future__ import annotations

import json
from pathlib import Path

from studio.cli.common import add_problem_option


def register(sub) -> None:
    p = sub.add_parser("codegen", help="generate self-contained C99 for a controller (500 Hz loop)",
                       description="Write C99 sources (header, step, CasADi math), a Makefile, a CMakeLists.txt, "
                                   "an example main (CSV on stdin -> voltages) and a timing harness into DIR, then "
                                   "compile them with gcc -std=c99 -pedantic -Wall -Wextra -Werror -O2 and report "
                                   "code size and static RAM. Run the result in the loop with "
                                   "'studio simulate --controller c:DIR'.")
    add_problem_option(p)
    p.add_argument("controller", metavar="CONTROLLER",
                   help="a controller file (JSON, from studio.codegen.save_controller) or a controller spec "
                        "such as clipped_optimal or lpv:results/lpv_design.json")
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write the C sources into (required)")
    p.add_argument("--name", default=None, metavar="PREFIX",
                   help="C prefix of every symbol (default: from the controller's name)")
    p.add_argument("--single", action="store_true",
                   help="single precision by default (casadi_real = float); either can be chosen at build time "
                        "with -D<NAME>_REAL=float|double")
    p.add_argument("--no-build", action="store_true", help="only write the files, do not compile them")
    p.add_argument("--json", action="store_true",
                   help="print the files and sizes as one JSON object on stdout instead of text")
    p.set_defaults(handler=cmd_codegen)


def _controller_from_file(path: Path, problem):
    """A controller file, or a design file of a kind the registry knows (LPV, clipped-optimal)."""
    from studio.codegen import load_controller
    from studio.controllers.registry import resolve
    from studio.controllers.clipped_optimal import FORMAT as CLIPPED_FORMAT
    from studio.fileio import artifact_format, read_json
    from studio.synthesis.storage import FORMAT as LPV_FORMAT, LEGACY as LPV_LEGACY

    fmt = artifact_format(read_json(path, "controller file"))
    if fmt in (LPV_FORMAT, LPV_LEGACY[0]):
        return resolve(f"lpv:{path}", problem)
    if fmt == CLIPPED_FORMAT:
        return resolve(f"clipped_optimal:{path}", problem)
    return load_controller(path, problem)


def _controller(spec: str, problem):
    from studio.controllers.registry import known_kinds, resolve
    from studio.errors import StudioInputError

    if Path(spec).is_file():
        return _controller_from_file(Path(spec), problem)
    kind = spec.partition(":")[0].strip().lower().replace("-", "_")
    if spec.endswith(".json") and kind not in known_kinds():
        raise StudioInputError(f"controller file not found: {spec}")
    controller = resolve(spec, problem)
    if getattr(controller, "step_function", None) is None:
        raise StudioInputError(f"controller {spec!r} has no CasADi step function: it cannot be generated to C")
    return controller


def cmd_codegen(args) -> int:
    from studio.codegen import STRICT_CFLAGS, generate, measure
    from studio.fileio import check_output_dir
    from studio.problem import load_problem

    check_output_dir(args.out, "--out")
    problem = load_problem(args.problem)
    controller = _controller(args.controller, problem)
    code = generate(controller, problem, args.out, name=args.name, real="float" if args.single else "double")
    out = {"name": code.name, "directory": str(code.directory), "controller": controller.name,
           "real": code.manifest["real"], "n_states": code.manifest["n_states"],
           "files": sorted(p.name for p in code.directory.iterdir() if p.is_file())}
    if not args.no_build:
        out["sizes"] = measure(code.directory).as_dict()
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"wrote {code.name} ({controller.name}, {out['n_states']} states, {out['real']}) to {code.directory}:")
    print("  " + " ".join(out["files"]))
    if "sizes" in out:
        s = out["sizes"]
        print(f"compiled warning-free with {' '.join(STRICT_CFLAGS)}")
        print(f"  code {s['code_bytes']} B, static RAM {s['static_ram_bytes']} B (state struct {s['state_bytes']} B, "
              f"static data {s['static_data_bytes']} B), stack <= {s['stack_bytes_bound']} B")
    print(f"run it in the loop: studio simulate --controller c:{code.directory} --record el-centro --pga 0.6")
    return 0
