"""Infrastructure: typed input errors, file readers, a user's module imported, unit constants,
atomic outputs, provenance, and the one parallel API (executors: a local pool or Dask)."""
