"""Sensors: ``observer`` (``Observer``), pro-SiVIC's observer with noise, bias, drift, dropouts,
latency and freezes."""
