"""The checking means (paper §4.1): parameters and band, the run, the report, certification, the paper's validation."""
