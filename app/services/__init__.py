"""Use cases: load state from repositories -> arrays -> prognostics -> persist, one transaction each."""
