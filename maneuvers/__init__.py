"""Sliding paths, force regulation, the arm's safety envelope and campaign plans."""
