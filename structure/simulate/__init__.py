"""Time response of the boom: fixed-step RK4 in the compiled core or numpy, loads, energy."""
