"""valve-health: the web service around :mod:`prognostics` (API, persistence, refit worker)."""
