"""Running checks: the worker pool and the stored jobs."""
