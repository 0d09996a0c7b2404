"""Data files shipped with reachlab (read with importlib.resources)."""
