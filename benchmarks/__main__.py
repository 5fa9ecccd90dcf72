"""`python -m benchmarks`: the Table 1 suite (see benchmarks/table1.py)."""

import sys

from benchmarks.table1 import main

sys.exit(main())
