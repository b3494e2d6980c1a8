"""What reads logs: ``report`` (the paper's normalized errors, absolute errors, figures; a graph's
``report:``) and the tables and figures of docs/results.md from the rows of the campaigns
``campaigns/paper.yaml`` and ``campaigns/level2.yaml`` (``experiments``, ``experiments_level2``), and
those of docs/ins-control.md from ``campaigns/ins.yaml`` and ``campaigns/ins_level2.yaml`` (``ins_study``)."""
