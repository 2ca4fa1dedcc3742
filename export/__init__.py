"""forcestate.export: the boom as an FMU (FMI 2.0 / 3.0), and a co-simulation master.
Depends on ``structure`` (and so ``joints``) and fmpy."""
