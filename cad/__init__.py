"""The CAD kernel side (CadQuery/OCP): the labelled test part, its exports, and the
reading of exact faces into plain descriptions for the numeric kernels."""
