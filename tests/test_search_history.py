"""The one history record of the searches: its JSON form, old run folders' records, `time_to_reach`."""

import json
import math

import pytest

from diffproxy.errors import CheckpointError
from diffproxy.search import HistoryRecord, time_to_reach
from diffproxy.search.history import records_from_json, records_to_json


def test_a_record_round_trips_through_json_with_its_terms_flat():
    r = HistoryRecord(3, 1.5, 0.4, 0.3, "adam", "proxy", {"iou": None, "feature": 0.25})
    doc = json.loads(json.dumps(r.to_json()))
    assert doc == {"step": 3, "seconds": 1.5, "phase": "adam", "kind": "proxy", "loss": 0.4, "best": 0.3,
                   "iou": None, "feature": 0.25}
    assert HistoryRecord.from_json(doc) == r
    assert records_from_json(records_to_json([r, r])) == [r, r]


def test_an_old_optimiser_record_and_a_csv_row_are_read_as_meant():
    old = HistoryRecord.from_json({"step": 2, "seconds": 0.5, "total": 1.25, "feature": 0.5, "style": 0.75})
    assert (old.loss, old.best, old.kind, old.terms) == (1.25, None, "real", {"feature": 0.5, "style": 0.75})
    row = HistoryRecord.from_json({"step": "4", "seconds": "2.0", "total": "0.5", "feature": "", "best": ""})
    assert (row.step, row.seconds, row.loss, row.best, row.terms) == (4, 2.0, 0.5, None, {"feature": None})


@pytest.mark.parametrize("doc", [{"seconds": 0.0, "loss": 1.0}, {"step": 0, "seconds": 0.0, "loss": "many"},
                                 {"step": 0, "seconds": 0.0, "loss": 1.0, "kind": "guess"}])
def test_a_record_that_is_not_one_is_a_clear_error(doc):
    with pytest.raises(CheckpointError, match="saved history record is unusable"):
        HistoryRecord.from_json(doc)


def test_time_to_reach_reads_the_best_or_the_loss_and_passes_over_records_without_it():
    history = [HistoryRecord(0, 1.0, 0.9, None, kind="proxy"), HistoryRecord(1, 2.0, 0.6, 0.6),
               HistoryRecord(2, 3.0, 0.8, 0.6), HistoryRecord(3, 4.0, 0.5, 0.5)]
    assert time_to_reach(history, 0.6) == 2.0 and time_to_reach(history, 0.55) == 4.0
    assert time_to_reach(history, 0.9, "loss") == 1.0 and time_to_reach(history, 0.7) == 2.0
    assert time_to_reach(history, 0.1) == math.inf and time_to_reach([], 1.0) == math.inf


def test_record_kinds_are_the_generator_modes():
    """The optimiser's stages pass their generator mode as the record kind: the two must stay one set."""
    from typing import get_args

    from diffproxy.graph.model import GeneratorMode
    from diffproxy.search.history import RecordKind

    assert get_args(RecordKind) == get_args(GeneratorMode)
