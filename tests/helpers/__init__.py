"""Helpers the tests share (simulator sessions, flights, hardware fakes): plain modules,
not test modules, importable because ``tests/`` is on ``sys.path`` (its conftest.py)."""
