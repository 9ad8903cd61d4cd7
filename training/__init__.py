"""Run configs, training loops, comparisons and the command line."""
