"""Value types of the API that the database and JSON can always hold.

- ``SafeStr``: a string without NUL and without lone UTF-16 surrogates.  PostgreSQL's text
  types cannot store U+0000 (the insert fails: a 500); SQLite would store it and hand it back
  truncated by some clients.  JSON's ``"\ud800"`` escape parses to a surrogate that no UTF-8
  encoder takes (the driver's encode fails: a 500, the connection dropped).  Every client
  string that reaches a text column is a ``SafeStr`` (bodies, form fields, query parameters),
  or goes through ``check_text`` (multipart file names).
- ``Finite``: a float that is neither NaN nor infinite.  Python's JSON parser accepts ``NaN``
  and ``Infinity``, which the database's JSON then refuses; bounds (``ge``/``le``) refuse them
  already, so this is for numbers without bounds.

``SafeStr`` declares its NUL rule as a pattern in the OpenAPI schema, so generated clients and
Schemathesis know what is refused (the surrogate rule is the validator's alone: see NUL_FREE).
"""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import AfterValidator, Field, GetJsonSchemaHandler
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import CoreSchema, PydanticCustomError

# JSON Schema (ECMA 262) pattern: no U+0000.  Lone surrogates are refused by the validator
# (a 422 naming the rule) but not written into the pattern: surrogate escapes in a pattern are
# not a regex that schema tools (Schemathesis, hypothesis-jsonschema) compile, and generated
# Unicode text never holds one.
NUL_FREE = "^[^\\x00]*$"

NUL_MESSAGE = "must not contain a NUL character (U+0000)"
SURROGATE_MESSAGE = "must not contain a lone UTF-16 surrogate (U+D800-U+DFFF): not Unicode text"
_SURROGATE = re.compile("[\\ud800-\\udfff]")


def _problem(value: str) -> tuple[str, str] | None:
    """(error type, message) of what makes ``value`` unstorable, or None."""
    if "\x00" in value:
        return "nul_character", NUL_MESSAGE
    if _SURROGATE.search(value):
        return "lone_surrogate", SURROGATE_MESSAGE
    return None


def check_text(value: str) -> str:
    """``value`` unchanged, or ValueError when it holds a NUL or a lone surrogate."""
    if (found := _problem(value)) is not None:
        raise ValueError(found[1])
    return value


def _storable(value: str) -> str:
    if (found := _problem(value)) is not None:
        raise PydanticCustomError(*found)
    return value


class _NulFreeSchema:
    def __get_pydantic_json_schema__(
        self, schema: CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        out = handler(schema)
        out.setdefault("pattern", NUL_FREE)
        return out


SafeStr = Annotated[str, AfterValidator(_storable), _NulFreeSchema()]
Finite = Annotated[float, Field(allow_inf_nan=False)]

__all__ = ["NUL_FREE", "SURROGATE_MESSAGE", "Finite", "SafeStr", "check_text"]
