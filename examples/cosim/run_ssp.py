"""Run the SSP file that `motorblocks cosim split.toml --ssp FILE` wrote, with fmpy's own SSP master, and set its
y1 beside the motorblocks master's (its CSV).

    python examples/cosim/run_ssp.py split.ssp cosim-split/split.csv

fmpy's master is Jacobi (every FMU reads the others' outputs of the step before) and the motorblocks master is
Gauss-Seidel in the diagram's order, so the two agree closely, not to the last bit.  fmpy's simulate_ssp runs FMI
1 and 2 FMUs only: export the FMUs with --fmi 2 for it.
"""
import sys

import numpy as np
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd

ssp, csv = sys.argv[1], sys.argv[2]
(values,) = read_ssd(ssp).system.parameterBindings[0].parameterValues  # the diagram's [inputs]
ours = np.genfromtxt(csv, delimiter=",", names=True, deletechars="")
res = simulate_ssp(ssp, stop_time=float(ours["time"][-1]), step_size=float(ours["time"][1]), parameter_set=values)
y1 = res[next(n for n in res.dtype.names if n.endswith("net.y1"))]
n = min(len(y1), len(ours) - 1)
gap = float(np.max(np.abs(y1[:n] - ours["net.y1"][1:n + 1])))
print(f"fmpy's SSP master: {len(y1)} steps, net.y1 from {y1.min():.3f} to {y1.max():.3f}; "
      f"largest gap to the motorblocks master {gap:.3g}")
assert np.all(np.isfinite(y1)) and gap < 0.05
