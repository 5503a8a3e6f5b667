"""Campaigns: a base case swept over any config field, run locally or on Dask (docs/campaigns.md).

Public API (imported lazily, so `import cfrpcut.campaign` stays light for spawned workers)::

    load_campaign(path) -> Campaign            # parse, expand, validate every case
    run_campaign(camp, out_dir, jobs=None, scheduler=None) -> Outcome
    results_table(out_dir) -> pandas.DataFrame
    job_script(jobqueue_spec) -> str
"""

from __future__ import annotations

_EXPORTS = {
    "load_campaign": "cfrpcut.campaign.expand",
    "expand": "cfrpcut.campaign.expand",
    "Campaign": "cfrpcut.campaign.expand",
    "ExpandedCase": "cfrpcut.campaign.expand",
    "run_campaign": "cfrpcut.campaign.run",
    "results_table": "cfrpcut.campaign.run",
    "case_states": "cfrpcut.campaign.run",
    "Outcome": "cfrpcut.campaign.run",
    "CampaignSpec": "cfrpcut.campaign.spec",
    "parse_campaign_text": "cfrpcut.campaign.spec",
    "physics_hash": "cfrpcut.campaign.naming",
    "make_alias": "cfrpcut.campaign.naming",
    "execute_case": "cfrpcut.campaign.executors",
    "LocalExecutor": "cfrpcut.campaign.executors",
    "DaskExecutor": "cfrpcut.campaign.executors",
    "job_script": "cfrpcut.campaign.executors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(name)
