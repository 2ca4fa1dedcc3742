"""Model versus measurement: the gap, in-situ link maps and the discrepancy workflow."""
