"""Batch runs: many photos against one or more graphs, one run folder per pair, resumable item by
item, split across machines by `--shard i/n`, with an `index.html` gallery.

    from diffproxy.batch import batch_items, run_batch
    items = batch_items(["photos/"], ["red_brick"], "out/batch")
    run_batch(items, items, "out/batch", method="ours", preset="fast")
"""

from .gallery import write_gallery
from .items import AUTO, BatchItem, ItemState, batch_items, item_state, parse_shard, shard
from .run import OUTCOMES, ItemOutcome, run_batch, run_item

__all__ = ["AUTO", "OUTCOMES", "BatchItem", "ItemOutcome", "ItemState", "batch_items", "item_state", "parse_shard", "run_batch",
           "run_item", "shard", "write_gallery"]
