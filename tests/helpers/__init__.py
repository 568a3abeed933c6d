"""What the tests share and do not test: real servers and the command line, a PostgreSQL,
OpenCAMLib, the faults they provoke, and the toolpaths they are given."""
