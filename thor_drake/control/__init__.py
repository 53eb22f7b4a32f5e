"""thor_drake.control."""
