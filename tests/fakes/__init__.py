"""Fakes and real stand-ins the tests share: the hidapi fake with real report bytes, the
throwaway PostgreSQL server fixture, and the hostile strings every export must survive."""
