"""Campaigns: a graph run many times over factors and random draws, each case reproducible bit for
bit, scored by the graph's report metrics, on a local pool or a Dask cluster (``dataflow campaign``).

- :mod:`.plan`: the campaign file, validated, and the cases it asks for;
- :mod:`.case`: one case, as a worker runs it;
- :mod:`.pools`: the local pool and the Dask cluster;
- :mod:`.results`: the results table on disk (jsonl, csv, parquet), resumable;
- :mod:`.runner`: the whole campaign, with a progress line;
- :mod:`.summary`: summary.md and the figures.
"""

from .plan import Campaign, Case, load_campaign, parse_campaign
from .runner import CampaignOutcome, default_out, dry_run, run_campaign

__all__ = ["Campaign", "Case", "CampaignOutcome", "load_campaign", "parse_campaign", "run_campaign",
           "default_out", "dry_run"]
