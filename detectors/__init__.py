"""Slip detectors: a small plug-in protocol, the shipped detectors (`psd`, `tcn`), and loading.

A detector sees what the exports hold: windows of the six barometers' zeroed counts in the
documented channel order (docs/trial-format.md), shape (batch, window, 6), and answers the
probability of slip at each window's last sample. See `detectors.base`.
"""

from detectors.base import Detector, DetectorIdentity, DetectorInput
from detectors.errors import DetectorError

__all__ = ["Detector", "DetectorError", "DetectorIdentity", "DetectorInput"]
