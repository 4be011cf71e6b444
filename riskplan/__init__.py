"""riskplan: risk-aware motion planning with learned trajectory primitives.

Importing the package is light: heavy libraries (torch, casadi, acados, commonroad, ray,
matplotlib) are imported only by the modules that need them.
"""

__version__ = "0.1.0"
