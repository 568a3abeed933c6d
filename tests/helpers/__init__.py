"""What the tests share and do not test: real servers and the command line, a PostgreSQL,
OpenCAMLib, the faults they provoke, and the toolpaths they are given."""

from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / "data"  # tests/data: small input files and their expected results
