"""bayeshead.bayes."""
