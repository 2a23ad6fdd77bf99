"""pidlab: learn matrix PID gains from a Jacobian experiment and compare them with LQR."""

__version__ = "0.1.0"
