"""blf-pin: position-constrained tracking of robot arms with an improved time-varying BLF."""

__version__ = "0.1.0"
