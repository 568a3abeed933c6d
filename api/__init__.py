"""The interfaces: FastAPI app, web form and command line — a thin layer over service/."""
