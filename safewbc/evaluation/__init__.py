"""Judging runs from the physics: the single-process runner, measured metrics and the summary,
the report rebuilt from a log, plots and the experiment suite."""
