"""Reproductions of the thesis figures and tables; run ``python -m papers.thesis``."""
