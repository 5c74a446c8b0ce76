"""The test oracle: literal reference controllers (``reference.py``), the one adapter that reads
the shipped controllers' state (``adapter.py``), and the tests that hold the two equal."""
