"""Test support shared by every WMM package: DDS isolation per run and the process-level graph harness."""
