"""thor_drake.estimation."""
