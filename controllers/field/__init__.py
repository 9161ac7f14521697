"""Field tools: recordings, trial logs, compare, the excitation drive and identify (docs/identify.md,
docs/deploy.md). They read what the robot did; the closed loop (the package above) does not need them."""
