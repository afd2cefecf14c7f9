"""Control: the quasi-static force model, the traction QP and the controller plugins.

Controllers are plugins registered in :data:`CONTROLLERS`; third-party ones load from the
``traction.controllers`` entry-point group or from ``module:Class`` strings.
"""

from ..registry import Registry
from .base import Command, Controller

__all__ = ["CONTROLLERS", "Command", "Controller", "make_controller"]

#: Controllers by name (imported lazily: the QP pulls in OSQP).
CONTROLLERS: Registry[Controller] = Registry(
    "controller",
    "traction.controllers",
    Controller,
    {
        "wheel-pi": "traction.control.wheel_pi:WheelPI",
        "traction-qp": "traction.control.traction_controller:TractionQPController",
    },
)


def make_controller(name: str, rover: object, dt: float, **params: object) -> Controller:
    """Build the controller ``name`` for a rover and a control period ``dt`` [s]."""
    return CONTROLLERS.make(name, rover, dt, **params)
