"""Experiments: the resumable multirotor Monte Carlo campaign of Sec. 8.2 and its report
(Table 1, Fig. 4, the comparison with the authors' MATLAB costs)."""

from .campaign import (CONFIG_FILE, DEFAULT_OUT, RUNS_FILE, TIMING_KEYS, CampaignError, ConfigMismatchError,
                       campaign_settings, code_fingerprint, load_runs, multirotor_campaign, parse_seeds,
                       parse_strategies, record_content, run_task)
from .report import (PAPER_TABLE1, Outcome, authors_filter, cost_statistics, find_matlab_csv, load_matlab_costs,
                     multirotor_report, outcomes_from_records, paired_statistics, summarize)

__all__ = [
    "multirotor_campaign", "multirotor_report", "load_runs", "parse_seeds", "parse_strategies", "record_content",
    "campaign_settings", "run_task", "code_fingerprint", "CampaignError", "ConfigMismatchError", "RUNS_FILE",
    "CONFIG_FILE", "DEFAULT_OUT", "TIMING_KEYS", "Outcome", "outcomes_from_records", "load_matlab_costs",
    "authors_filter", "summarize", "cost_statistics", "paired_statistics", "find_matlab_csv", "PAPER_TABLE1",
]
