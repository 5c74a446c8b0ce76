"""fosmc: robust position tracking of nonholonomic wheeled mobile robots.

Implements N. Kumar and K. S. Chaudhary, "Position tracking control of nonholonomic
mobile robots via H-infinity-based adaptive fractional-order sliding mode controller",
Mathematical Modelling and Control 5(1):121-130, 2025, doi:10.3934/mmc.2025009.
"""

from fosmc._version import __version__


def __getattr__(name):  # fosmc.Tracker without importing the controllers at `import fosmc`
    if name == "Tracker":
        from fosmc.tracker import Tracker

        return Tracker
    raise AttributeError(f"module 'fosmc' has no attribute {name!r}")


__all__ = ["__version__", "Tracker"]
