"""Search policies: the paper's heuristics and reference limits."""
