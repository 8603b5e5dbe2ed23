import sys, signal, traceback
from studio import interrupts
import studio.interrupts as I
orig = I._command_handler
def spy(signum, frame):
    inside = I._inside_import(frame)
    print(f"sig {signum} inside={inside} at {frame.f_code.co_filename}:{frame.f_lineno}", file=sys.stderr)
    return orig(signum, frame)
I._command_handler = spy
from studio.cli import main
sys.exit(main(sys.argv[1:]))
