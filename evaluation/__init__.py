"""Repeatability trials through the running service, scored from the
simulator's truth (which the controller never sees), like the paper's Table 1."""
