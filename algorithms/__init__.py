"""Algorithms, one module each, importing only ``morlbench.core`` (``tests/test_architecture.py`` checks it)."""
