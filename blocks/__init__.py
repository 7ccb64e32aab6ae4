"""The component library.  Every block type registers itself by class name,
which is the ``type`` a diagram file names."""
from ._core import REGISTRY, Block, Option, Param, Port, RandomInput, StartParam, State, register
from ._functions import ACTIVATIONS, sigmoid, stop_gradient
from ._initialisers import Initialiser, parse_initialiser
from . import agents, arm_tasks, arms, imported, neural, oscillators, signals, sources  # noqa: F401  (registers the blocks)
from .arms import PlanarArm, TwoArmManipulator, TwoLinkArm, TwoLinkDynamics
from .agents import SRVAgent
from .neural import CTRNN, MLP
from .oscillators import CoupledOscillators, Stein
from .arm_tasks import ButtonTask, GoalTask, PlannedReach, ReachTask
from .signals import Demux, Distal, Gain, Integrator, Mux, Nearest, Saturation, Selector, Sum, ZeroOrderHold
from .sources import Constant, FrequencyTask, MeanTask, OscillationTask, PhaseTask, RandomSource, Sine, Step

__all__ = [
    "ACTIVATIONS", "REGISTRY", "Block", "Option", "Param", "Port", "RandomInput", "StartParam", "State", "register", "sigmoid",
    "stop_gradient",
    "Initialiser", "parse_initialiser",
    "SRVAgent", "CTRNN", "MLP", "CoupledOscillators", "Stein", "PlanarArm", "TwoArmManipulator", "TwoLinkArm", "TwoLinkDynamics",
    "ButtonTask", "GoalTask", "PlannedReach", "ReachTask",
    "Demux", "Distal", "Gain", "Integrator", "Mux", "Nearest", "Saturation", "Selector", "Sum", "ZeroOrderHold",
    "Constant", "FrequencyTask", "MeanTask", "OscillationTask", "PhaseTask", "RandomSource", "Sine", "Step",
]
