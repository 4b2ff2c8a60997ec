"""drill_sim: the pure core of drill-rig (no ROS).

Parameters (tables 4.1, 5.1), set-valued friction laws, the torsional (4.1)
and torsional + lateral (5.1) models of the TU/e drill-string rig, an
event-driven simulator with exact stick phases, sensors, signal processing
and steady-state analysis. numpy/scipy only.
"""

from drill_sim.model.inputs import (
    FixLateral,
    Hold,
    Kick,
    ReleaseLateral,
    VoltageSchedule,
    read_schedule,
)
from drill_sim.model.models import FullModel, TorsionalModel, make_model
from drill_sim.model.parameters import ParameterError, RigParameters, load_parameters
from drill_sim.simulate.simulator import SimulationResult, Simulator, Trajectory, simulate

__all__ = [
    "FixLateral", "Hold", "Kick", "ReleaseLateral", "VoltageSchedule", "read_schedule",
    "FullModel", "TorsionalModel", "make_model", "ParameterError", "RigParameters",
    "load_parameters", "SimulationResult", "Simulator", "Trajectory", "simulate",
]
