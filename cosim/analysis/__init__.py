"""Analysis: pure functions of a run's tables (metrics, oscillation, validity, coverage) and the
linearization of a plant."""
