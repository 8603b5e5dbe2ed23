import sys
try:
    import numpy, scipy.linalg, casadi, cvxpy, matplotlib.pyplot
except KeyboardInterrupt:
    print("caught", file=sys.stderr); sys.exit(130)
print("done", file=sys.stderr)
