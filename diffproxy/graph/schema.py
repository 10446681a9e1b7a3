"""The graph JSON Schema and structural validation with messages that name the node and field.

The schema (schema.json beside this file) checks structure only: which fields exist and their
JSON types. Everything that needs the registries (node types, input slots, parameter ranges) is
checked by the loader.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import jsonschema
from jsonschema.exceptions import best_match

from ..errors import GraphError

SCHEMA_PATH = Path(__file__).with_name("schema.json")


@lru_cache(maxsize=1)
def schema() -> dict[str, Any]:
    """The graph JSON Schema as a dict."""
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


@lru_cache(maxsize=1)
def _validator() -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(schema())


def _where(path: list[Any] | tuple[Any, ...]) -> str:
    """'node 'x', field 'params.gap'' for a JSON path inside a node, else 'field 'outputs.normal''."""
    parts = [str(p) for p in path]
    if len(parts) >= 2 and parts[0] == "nodes":
        field = ".".join(parts[2:])
        return f"node '{parts[1]}'" + (f", field '{field}'" if field else "")
    return f"field '{'.'.join(parts)}'" if parts else "top level"


def check_structure(doc: Any, source: str) -> None:
    """Raise a `GraphError` for the most relevant schema violation of `doc`, if any."""
    if not isinstance(doc, Mapping):
        raise GraphError(f"graph '{source}': the top level must be a JSON object, got {type(doc).__name__}")
    error = best_match(_validator().iter_errors(doc))
    if error is None:
        return
    path = list(error.absolute_path)
    if error.validator == "additionalProperties" and isinstance(error.instance, Mapping):
        allowed = set(error.schema.get("properties", {}))
        extra = sorted(k for k in error.instance if k not in allowed)
        if extra:
            path = path + [extra[0]]
            known = ", ".join(sorted(allowed))
            raise GraphError(f"graph '{source}': {_where(path)}: unknown field (allowed here: {known})")
    if "propertyNames" in error.schema_path:
        raise GraphError(f"graph '{source}': node id {error.instance!r} must start with a letter or '_' "
                         f"and contain only letters, digits, '_' and '-'")
    message = error.message
    if path and path[-1] == "optimize":
        message = f"expected true, false or a list of parameter names, got {error.instance!r}"
    raise GraphError(f"graph '{source}': {_where(path)}: {message}")
