"""thor_drake.analysis."""
