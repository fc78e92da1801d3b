"""bayeshead.analysis."""
