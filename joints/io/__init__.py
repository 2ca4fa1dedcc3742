"""Files of one joint: measured records (CSV, NPZ, MAT, UFF 58), joint files, atomic writes."""
