"""What a grid point of a check can be: its status, named once (the report, the files, the
maps and the API's schemas read them from here; the numeric code is the index)."""

STATUSES = ("in_band", "excess", "gouge", "unreachable", "uncut", "not_checkable")
IN_BAND, EXCESS, GOUGE, UNREACHABLE, UNCUT, NOT_CHECKABLE = range(6)

# as the maps, the report page and the 3D view (web/src/viewer.js) draw them
STATUS_COLOURS = {
    "in_band": "#3a9d5d",
    "excess": "#2b6cb0",
    "gouge": "#d62728",
    "unreachable": "#9e9e9e",
    "uncut": "#f2c744",
    "not_checkable": "#8e44ad",
}
MEANINGS = {
    "in_band": "within the band",
    "excess": "material left above the band",
    "gouge": "cut below the band",
    "unreachable": "excess the tool cannot remove: the part's, not the toolpath's",
    "uncut": "the tool never came there",
    "not_checkable": "the nominal face is vertical there",
}
