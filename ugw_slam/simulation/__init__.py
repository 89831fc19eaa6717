"""The simulated world's signals: pulse-echo simulator, simulated datasets, drives."""
