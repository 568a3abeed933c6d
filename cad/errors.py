"""The CAD side's one error, where the part's numbers are checked (cad.layout) and where its
geometry is built (cad.occ): importing it needs no OpenCascade."""


class CadError(ValueError):
    """A geometric construction failed or a parameter makes the part impossible."""


class PartTooLarge(CadError):
    """A customer's model over one of cad.limits.PartLimits (`limit` names it)."""

    def __init__(self, limit: str, message: str):
        self.limit = limit
        super().__init__(message)
