"""A seeded fuzz suite of exolog (issue 13): ``python -m tests.fuzz --cases 10000``."""
