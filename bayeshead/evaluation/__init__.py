"""bayeshead.evaluation."""
