"""robustpiezo: interval and robust analysis of piezoelectric actuators with a collocated sensor."""

__version__ = "0.1.0"

from .intervals import Interval, interval  # noqa: E402  (registers the Interval kind)

__all__ = ["Interval", "interval", "__version__"]
