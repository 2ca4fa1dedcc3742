"""forcestate.structure: many joints. The lumped boom of the paper's Fig. 1, its 1 g and
orbit states, linearized M, K, C and modes, time integration, and the discrepancy workflow.
Depends on ``joints`` only."""
