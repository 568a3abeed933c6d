"""A customer's STEP model described for the service (cad.customer reads it): its record as
JSON, or the error that refuses it in the service's terms (ParameterError on the file, or
LimitError naming the limit it is over)."""

from __future__ import annotations

from typing import Any

from cad.customer import read_customer_part
from cad.errors import CadError, PartTooLarge
from cad.limits import PartLimits
from service.errors import LimitError, ParameterError


def describe_part(data: bytes, name: str, limits: PartLimits | None = None) -> dict[str, Any]:
    """The record of the part a STEP file holds (cad.customer.PartRecord's JSON)."""
    try:
        return read_customer_part(data, name, limits or PartLimits()).record.as_json()
    except PartTooLarge as exc:
        raise LimitError(exc.limit, str(exc)) from None
    except CadError as exc:
        raise ParameterError("file", str(exc)) from None
