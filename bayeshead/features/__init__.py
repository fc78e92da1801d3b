"""bayeshead.features."""
