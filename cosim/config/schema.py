"""From the typed models to the user: pydantic's errors as one ``dotted.key: reason`` line, and the
published JSON Schema of the scenario and campaign files (``python -m cosim schema``).
"""

from __future__ import annotations

import re

#: A key holding these would read as a path of several keys: it is quoted, as TOML writes it.
_PATH_CHARS = re.compile(r"[.\[\]]")

#: pydantic's type errors, as what the key must be.
_MUST_BE = {
    "float_type": "a number",
    "float_parsing": "a number",
    "int_type": "an integer",
    "int_parsing": "an integer",
    "int_from_float": "an integer",
    "string_type": "a string",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "model_type": "a table",
    "model_attributes_type": "a table",
    "dict_type": "a table",
    "list_type": "an array of tables",
}
_COMPARE = {
    "greater_than": ("gt", ">"),
    "greater_than_equal": ("ge", ">="),
    "less_than": ("lt", "<"),
    "less_than_equal": ("le", "<="),
}


def type_name(value):
    """A TOML value's type in words."""
    return {
        dict: "a table",
        list: "an array",
        str: "a string",
        bool: "a boolean",
        int: "an integer",
        float: "a number",
    }.get(type(value), type(value).__name__)


#: Tables that are themselves a union on ``kind`` (their tag follows the table's name).
_UNION_TABLES = ("controller",)


def dotted(loc, tags=frozenset()):
    """``("faults", 0, "runaway", "rate_deg_s")`` -> ``faults[0].rate_deg_s``.

    A union's tag after a list index or a union table's name (``controller``), or any tag written
    ``<like this>`` (pydantic names the member it tried), and the ``[key]`` marker of a dict key are
    dropped; a key holding ``.`` or ``[`` is quoted (``parameters."a.b"``).
    """
    out = ""
    previous = None
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part == "[key]" or (
            part in tags
            and (isinstance(previous, int) or part.startswith("<") or previous in _UNION_TABLES)
        ):
            pass
        else:
            name = f'"{part}"' if _PATH_CHARS.search(part) else part
            out += f".{name}" if out else name
        previous = part
    return out


def first_error(exc, tags=frozenset(), unknown=None, fault_params=(), required=None):
    """The first error of a pydantic ``ValidationError`` as ``(dotted key, reason)``.

    Parameters
    ----------
    exc : pydantic.ValidationError
    tags : set of str
        The discriminated unions' tags (dropped from the location).
    unknown : dict, optional
        Dotted table -> what to say of a key it does not know (default "unknown key").
    fault_params : tuple of str
        Keys of some union member: an unknown one of them is "not a parameter of a '<tag>' ...".
    required : dict, optional
        Dotted key -> what to say when it is missing or empty (default "required key is missing").
    """
    err = exc.errors(include_url=False)[0]
    loc = tuple(err["loc"]) + tuple((err.get("ctx") or {}).get("at", ()))
    kind, ctx, value = err["type"], err.get("ctx") or {}, err.get("input")
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        loc += (ctx["discriminator"].strip("'"),)
    if kind == "union_kind":  # a table chosen by a callable on its ``kind`` (default given)
        loc += ("kind",)
        given = value.get("kind") if isinstance(value, dict) else value
        reason = (
            f"must be a string, not {type_name(given)}"
            if not isinstance(given, str)
            else f"must be one of {ctx['expected']}, not {given!r}"
        )
        return dotted(loc, tags), reason
    key = dotted(loc, tags)
    if kind in ("missing", "too_short") and key in (required or {}):
        return key, required[key]
    parent = dotted(loc[:-2] if loc[-1:] == ("[key]",) else loc[:-1], tags)
    return key, _reason(
        kind, ctx, value, loc, tags, (unknown or {}).get(parent), fault_params
    ) or err["msg"]


def _reason(kind, ctx, value, loc, tags, unknown, fault_params):
    """The plain sentence for one pydantic error, or None for pydantic's own."""
    if kind == "cosim":
        return ctx["reason"]
    if kind == "missing":
        return "required key is missing"
    if kind == "extra_forbidden":
        tag = next((p for p in loc if p in tags), None)
        if tag is not None and loc[-1] in fault_params:
            return f"not a parameter of a {tag!r} fault"
        return unknown or "unknown key"
    if kind == "literal_error":
        if loc and loc[-1] == "[key]":
            return unknown or "unknown key"
        if not isinstance(value, str):
            return f"must be a string, not {type_name(value)}"
        return f"must be one of {ctx['expected'].replace(' or ', ', ')}, not {value!r}"
    if kind == "union_tag_invalid":
        tag = value.get(loc[-1]) if isinstance(value, dict) else None
        if not isinstance(tag, str):
            return f"must be a string, not {type_name(tag)}"
        return f"must be one of {ctx['expected_tags']}, not {ctx['tag']!r}"
    if kind == "union_tag_not_found":
        return "required key is missing"
    if kind in _MUST_BE:
        return f"must be {_MUST_BE[kind]}, not {type_name(value)}"
    if kind == "finite_number":
        return "must be finite"
    if kind in _COMPARE:
        name, sign = _COMPARE[kind]
        shown = f", not {value:g}" if isinstance(value, (int, float)) else ""
        return f"must be {sign} {ctx[name]:g}{shown}"
    return None


def json_schema(name):
    """The JSON Schema (a dict) of a ``"scenario"`` or ``"campaign"`` file."""
    if name == "scenario":
        from cosim.config.models import ScenarioFile as model
    elif name == "campaign":
        from cosim.config.campaign_models import CampaignFile as model
    else:
        raise ValueError(f"no schema named {name!r}")
    schema = model.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = f"cosim {name} file"
    return schema
