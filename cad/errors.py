"""The CAD side's one error, where the part's numbers are checked (cad.layout) and where its
geometry is built (cad.occ): importing it needs no OpenCascade."""


class CadError(ValueError):
    """A geometric construction failed or a parameter makes the part impossible."""
