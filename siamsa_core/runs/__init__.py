"""Runs of a tracker over datasets: the one-pass evaluation (OPE) runner and the tuning grid."""
