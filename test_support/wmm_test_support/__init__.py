"""Test support of the WMM repository (not a ROS package, never installed on the robot): the pytest
plugin with the graph fixtures, the graph-reading waits, the launch stand-ins and the lockstep probe.
The product's own process runner and DDS isolation are ``wmm_sim.process_graph`` and
``wmm_sim.dds_isolation``."""
