"""The comparisons: the paper's cases, the stated case sets, the tuning search, sweeps."""
