"""Readers and writers of data files: FRF sets (UFF58, CSV), test-rig acquisitions."""
