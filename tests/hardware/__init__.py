"""Opt-in tests on a real board: skipped unless ``--hw-serial PORT`` is given (see conftest)."""
