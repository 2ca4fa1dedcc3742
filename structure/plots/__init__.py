"""Figures of the boom: 1 g versus orbit, modes, time responses, the discrepancy workflow."""
