"""genfuzzy: genetic-fuzzy inverse identification and online inverse control.

A reference implementation of A. A. Ali and E. A. Abd, "Genetic-Fuzzy Inverse Controller for a
Robot Arm Suitable for On Line Applications" (2005), and beyond. The public API is re-exported
here; the submodules hold the rest.
"""

__version__ = "0.1.0"

from .experiments import run_scenario
from .fuzzy import FuzzySystem, LinearFuzzySystem, load_system
from .identification import IdentifierConfig, identify
from .loop import LoopConfig, run_online
from .plant import ArmParams, SingleLinkArm
from .results import RunResult
from .scenarios import Scenario, load_scenario

__all__ = [
    "__version__",
    "ArmParams",
    "FuzzySystem",
    "IdentifierConfig",
    "LinearFuzzySystem",
    "LoopConfig",
    "RunResult",
    "Scenario",
    "SingleLinkArm",
    "identify",
    "load_scenario",
    "load_system",
    "run_online",
    "run_scenario",
]
