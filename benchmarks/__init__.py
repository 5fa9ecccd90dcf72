"""The benchmarks: `python -m benchmarks` runs the Table 1 suite (table1.py); the other
modules are scripts of their own (`python benchmarks/startup.py`, ...). Timings live
here, never in the tests: the tests run the suite at a tiny size and check its results."""
