"""The search toolkit below the optimiser, the mask fitter and the proxy inversion: the run folder,
the Adam loop, CMA-ES with an exactly restorable state and its loop, the best-of-K sample search, the
coordinate-descent loop and the one history record."""

from .adam import MAX_SKIPPED_IN_A_ROW, AdamResult, AdamSnapshot, AdamStore, FileStore, run_adam
from .cmaes import SIGMA0, CMAProgress, ResumableCMA, run_cmaes
from .coordinate_descent import coordinate_descent, joint_blocks, spec_values
from .history import HistoryRecord, RecordKind, time_to_reach
from .run_dir import RunDir
from .samples import SampleScores, score_samples

__all__ = ["MAX_SKIPPED_IN_A_ROW", "AdamResult", "AdamSnapshot", "AdamStore", "FileStore", "HistoryRecord", "RecordKind", "CMAProgress", "RunDir", "ResumableCMA", "SIGMA0", "SampleScores", "coordinate_descent", "joint_blocks", "spec_values", "run_adam", "run_cmaes", "score_samples", "time_to_reach"]
