"""The search toolkit below the optimiser, the mask fitter and the proxy inversion: the run folder,
CMA-ES with an exactly restorable state, the coordinate-descent loop and the history's one reading."""

from .cmaes import SIGMA0, ResumableCMA
from .coordinate_descent import coordinate_descent, joint_blocks, spec_values
from .history import time_to_reach
from .run_dir import RunDir

__all__ = ["RunDir", "ResumableCMA", "SIGMA0", "coordinate_descent", "joint_blocks", "spec_values", "time_to_reach"]
