"""What reads logs: ``report`` (the paper's normalized errors, absolute errors, figures; a graph's
``report:``) and the experiment runners behind docs/results.md (``experiments``, ``experiments_level2``)."""
