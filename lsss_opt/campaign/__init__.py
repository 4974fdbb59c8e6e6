"""Test campaigns: capacity checks of buildings x records x placements on a
Dask cluster (embedded LocalCluster or the user's scheduler)."""

from __future__ import annotations

from ._file import Campaign, CampaignCase, CheckSettings, campaign_from_mapping, load_campaign
from ._html import campaign_html
from ._run import CampaignResult, read_rows, run_campaign
from ._task import COLUMNS, run_case

__all__ = [
    "COLUMNS",
    "Campaign",
    "CampaignCase",
    "CampaignResult",
    "CheckSettings",
    "campaign_from_mapping",
    "campaign_html",
    "load_campaign",
    "read_rows",
    "run_campaign",
    "run_case",
]
