"""Toolpaths: the model every reader produces, the formats (readers, writers, detection), and
the reference toolpaths (generate/)."""
