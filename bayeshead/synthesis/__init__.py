"""bayeshead.synthesis."""
