"""thor_drake.planning."""
