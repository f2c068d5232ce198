"""Rerun logging of trials, offline and live."""
