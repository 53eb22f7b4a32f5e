"""thor_drake: the THOR series-elastic humanoid control stack on Drake."""

__version__ = "0.1.0"
