"""The routes, one module per resource: operations, the test part, reference toolpaths,
reports, and the web pages."""
