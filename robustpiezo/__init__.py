"""robustpiezo: interval and robust analysis of piezoelectric actuators with a collocated sensor."""

__version__ = "0.1.0"

from .intervals import Interval, interval

__all__ = ["Interval", "__version__", "interval"]
