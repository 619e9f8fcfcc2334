"""Experiments that reproduce (or test) the paper's claims; each a `python -m` entry point."""
