"""thor_drake.world."""
