"""Write the OpenAPI document of the app to openapi.json (python -m api.openapi_export)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def document() -> str:
    from api.main import app

    return json.dumps(app.openapi(), indent=2, sort_keys=True) + "\n"


def main() -> int:
    (ROOT / "openapi.json").write_text(document())
    print(ROOT / "openapi.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
