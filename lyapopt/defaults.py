"""Defaults that the library and the command line share, in the core, so that both layers read
them: optimize-V's bound on kappa (core) and tune's (closed loop) are one constant, and the
command line's --help shows what Objective and Space use.

The law's options ``lyapopt tune`` searches with unless told (docs/tune.md): the defaults of
``controllers.tune.Objective``, of ``lyapopt tune``'s flags and of the benchmarks. The bound on
kappa(V) of each search (docs/tune.md, "Search space"; docs/commands.md, optimize-V)."""

from __future__ import annotations

TUNE_SATURATION = "time_scale"  # of the continuous mode (docs/tune.md, "Saturation")
TUNE_HEADING_MARGIN = 0.5  # rad (docs/tune.md, "The heading margin": measured best of inf, 0.5 and 0)
TUNE_ESTIMATOR_GAIN = 1.0  # every pose trusted (docs/tune.md, "The pose estimate")
TUNE_SOFTENING = 0.01  # of the oscillation amplitude (docs/tune.md, "The softened amplitude")
TUNE_PLANTS = 4  # the field robot and 3 drawn around it (docs/tune.md, "Robust to the plant")

KAPPA_MAX = 16.0  # optimize-V's bound on the eigenvalue ratio of P (and tune's, for x^T P x)
# tune's, per family: the lateral term raises kappa(V)
TUNE_KAPPA_MAX = {"lateral": 40.0, "quadratic": KAPPA_MAX, "sos": 40.0}

# the one meaning of --starts in every command (controllers.starts.get_starts reads it)
START_SET_HELP = "ring32, ring8, published, ring:N (the published start and N-1 on the ring) or a CSV x,y,theta"
