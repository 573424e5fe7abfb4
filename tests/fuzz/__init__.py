"""A seeded fuzz suite of exolog (docs/FUZZ.md): ``python -m tests.fuzz --cases 10000``."""
