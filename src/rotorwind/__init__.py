"""rotorwind: 3-D wind estimation from the measured motion of a rotorcraft."""

__version__ = "0.1.0"
