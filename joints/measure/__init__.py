"""The instrument chain: transducer models, proof-mass calibration, derived channels, sync."""
