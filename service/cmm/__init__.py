"""The machining-process link (paper §4.2): CMM probe plans from the CL data, DMIS."""
