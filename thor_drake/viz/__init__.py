"""thor_drake.viz."""
