"""Slip labels, windows, balancing, splits and dataset exports."""
