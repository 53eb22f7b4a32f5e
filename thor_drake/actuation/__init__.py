"""thor_drake.actuation."""
