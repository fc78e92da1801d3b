"""bayeshead.models."""
