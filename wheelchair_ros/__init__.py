"""wheelchair_ros: the boundary-point model of wheelchair racing (Schenk, NJIT 2000) for the mocap lab."""

__version__ = "0.1.0"
