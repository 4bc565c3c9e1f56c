"""wheelchair_ros: the boundary-point model of wheelchair racing (Schenk, NJIT 2000) for the mocap lab.

Every solver, analysis and search result is a frozen dataclass with ``success``, ``status`` (a
:class:`wheelchair_ros.results.Status`) and ``message``; public functions take data positionally and
options keyword-only.
"""

__version__ = "0.1.0"
