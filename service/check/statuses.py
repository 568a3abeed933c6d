"""What a grid point of a check can be: its status, named once (the report, the files, the
maps and the API's schemas read them from here; the numeric code is the index)."""

STATUSES = ("in_band", "excess", "gouge", "unreachable", "uncut", "not_checkable")
IN_BAND, EXCESS, GOUGE, UNREACHABLE, UNCUT, NOT_CHECKABLE = range(6)
