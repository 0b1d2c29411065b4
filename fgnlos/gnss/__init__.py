"""GNSS measurements: RINEX readers, broadcast orbits, the measurement model,
weights and the weighted least-squares snapshot solver."""
