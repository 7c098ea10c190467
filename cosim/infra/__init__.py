"""Infrastructure: typed input errors, unit constants, atomic outputs, provenance, worker processes."""
