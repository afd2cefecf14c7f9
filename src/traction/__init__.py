"""traction: closed-loop traction-control trials for rocker-bogie rovers."""

__version__ = "0.1.0"
