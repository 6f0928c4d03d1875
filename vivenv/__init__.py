"""vivenv: vortex-induced vibration of a viscoelastic beam with a tuned mass damper."""

from .integrate import DEFAULT_DT, SimulationDiverged, Simulator, Trajectory, reference_solve
from .model import assemble
from .params import SystemParams, default_params, preset

__all__ = [
    "DEFAULT_DT",
    "SimulationDiverged",
    "Simulator",
    "SystemParams",
    "Trajectory",
    "assemble",
    "default_params",
    "preset",
    "reference_solve",
]
__version__ = "0.1.0"
