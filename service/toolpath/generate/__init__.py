"""Reference toolpaths on the exact faces: the paper's technique a (drop_zigzag) and
technique b (offset), their parameters and limits (params), and the kept files (files)."""
