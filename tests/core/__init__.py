"""Tests of pidlab's numerical core (a package, so module names cannot clash with tests/api)."""
