"""A dataset folder as an `OutputFolder`: locked while written, every file in its manifest.

Dataset files diffproxy has no record of (a run of before the manifest, or shards copied in from
another machine to merge) are the dataset's own; any other file makes the folder refused.
"""

from __future__ import annotations

import re
from pathlib import Path

from ..errors import DatasetError
from ..output_folder import OutputFolder, open_folder

KIND = "dataset"
DATASET_FILE = re.compile(r"shard-\d+\.(json|images\.npy|params\.npy)|manifest\.json")
"""The names a dataset folder's own files have."""
DATASET_TEMPORARY = re.compile(r"\.(shard-\d+\.(json|images\.npy|params\.npy)|manifest\.json)\..*\.tmp")


def open_dataset_folder(root: str | Path) -> OutputFolder:
    """Lock `root` as a dataset folder. Refused: another command's output, and any file that is not
    a dataset file (`DATASET_FILE`); dataset files diffproxy has no record of (an older run's, or
    shards copied in to merge) are recorded as the dataset's own (their content is checked by the
    caller against the dataset spec before any is used)."""
    folder = open_folder(root, KIND)
    try:
        if theirs := folder.other_owner():
            raise DatasetError(f"dataset folder '{folder.path}' holds the output of `diffproxy {theirs}`; "
                               f"choose another folder")
        unrecorded = [n for n in folder.foreign() if not DATASET_TEMPORARY.fullmatch(n)]
        foreign = [n for n in unrecorded if not DATASET_FILE.fullmatch(n)]
        if foreign:
            raise DatasetError(f"dataset folder '{folder.path}' holds files diffproxy did not write "
                               f"({', '.join(foreign[:3])}{', …' if len(foreign) > 3 else ''}); move them "
                               f"away or choose another folder")
        folder.record(folder.path / n for n in unrecorded)
        folder.claim()
    except BaseException:
        folder.close()
        raise
    return folder
