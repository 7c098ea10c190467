"""The published JSON Schema (``python -m cosim schema``): every shipped file satisfies it, a bad
file does not, and it names every physical bound with its reason.

No jsonschema package is installed (and none is added for one test): ``conforms`` checks the subset
of JSON Schema that pydantic emits for these models (type, properties, required,
additionalProperties, propertyNames, items, const/enum, min/max and their exclusive forms, anyOf,
oneOf with a discriminator, $ref). It reads only the printed schema, never the models.
"""

import json
import subprocess
import sys
import tomllib

import pytest

from cosim import PROJECT_ROOT
from cosim.config.scenario import BOUNDS

_TYPES = {
    "object": dict,
    "array": list,
    "string": str,
    "boolean": bool,
    "integer": int,
    "number": (int, float),
    "null": type(None),
}


def printed_schema(kind):
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", "schema", kind],
        capture_output=True,
        text=True,
        cwd=PROJECT_ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def conforms(value, schema, root, path="$"):
    """The list of places where ``value`` breaks ``schema`` (empty when it conforms)."""
    if "$ref" in schema:
        return conforms(value, root["$defs"][schema["$ref"].rsplit("/", 1)[1]], root, path)
    if "anyOf" in schema:
        tries = [conforms(value, s, root, path) for s in schema["anyOf"]]
        return [] if any(not t for t in tries) else min(tries, key=len)
    if "oneOf" in schema and "discriminator" not in schema:
        tries = [conforms(value, s, root, path) for s in schema["oneOf"]]
        return [] if sum(not t for t in tries) == 1 else [f"{path}: not exactly one of the members"]
    if "oneOf" in schema:
        disc = schema["discriminator"]
        ref = (
            disc["mapping"].get(value.get(disc["propertyName"]))
            if isinstance(value, dict)
            else None
        )
        return (
            conforms(value, {"$ref": ref}, root, path)
            if ref
            else [f"{path}: no member for {value!r}"]
        )
    errors = []
    if "type" in schema:
        kind = _TYPES[schema["type"]]
        if not isinstance(value, kind) or (isinstance(value, bool) and schema["type"] != "boolean"):
            return [f"{path}: not {schema['type']}"]
    if (
        "const" in schema
        and value != schema["const"]
        or "enum" in schema
        and value not in schema["enum"]
    ):
        errors.append(f"{path}: {value!r} not allowed")
    for word, bad in (
        ("minimum", lambda v, b: v < b),
        ("maximum", lambda v, b: v > b),
        ("exclusiveMinimum", lambda v, b: v <= b),
        ("exclusiveMaximum", lambda v, b: v >= b),
    ):
        if word in schema and bad(value, schema[word]):
            errors.append(f"{path}: {value} breaks {word} {schema[word]}")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        errors += [f"{path}.{k}: required" for k in schema.get("required", []) if k not in value]
        for key, item in value.items():
            if "propertyNames" in schema:
                errors += conforms(key, schema["propertyNames"], root, f"{path}.{key}(name)")
            if key in props:
                errors += conforms(item, props[key], root, f"{path}.{key}")
            elif schema.get("additionalProperties") is False:
                errors.append(f"{path}.{key}: unknown")
            elif isinstance(schema.get("additionalProperties"), dict):
                errors += conforms(item, schema["additionalProperties"], root, f"{path}.{key}")
    if isinstance(value, list) and "items" in schema:
        for i, item in enumerate(value):
            errors += conforms(item, schema["items"], root, f"{path}[{i}]")
    return errors


@pytest.fixture(scope="module")
def scenario_schema():
    return printed_schema("scenario")


def test_every_shipped_scenario_satisfies_the_printed_schema(scenario_schema):
    files = sorted((PROJECT_ROOT / "scenarios").glob("*.toml")) + sorted(
        (PROJECT_ROOT / "campaigns" / "base").glob("*.toml")
    )
    assert len(files) >= 11
    for path in files:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        assert conforms(data, scenario_schema, scenario_schema) == [], path


def test_the_schema_refuses_what_the_loader_refuses(scenario_schema):
    data = tomllib.loads(
        (PROJECT_ROOT / "scenarios" / "stab_runaway.toml").read_text(encoding="utf-8")
    )
    data["faults"][0]["rate_deg_s"] = 0.0  # below the 0.01 deg/s bound
    data["initial"] = {**data.get("initial", {}), "mass_kgs": 1.0}  # a misspelt key
    data["thresholds"]["no_such_metric"] = 1.0
    errors = conforms(data, scenario_schema, scenario_schema)
    assert any("faults[0].rate_deg_s" in e and "minimum" in e for e in errors), errors
    assert any("initial.mass_kgs: unknown" in e for e in errors), errors
    assert any("no_such_metric(name)" in e for e in errors), errors


def _bounded_properties(node, found):
    """Every (description, limits) of a property with numeric limits, anywhere in the schema."""
    if isinstance(node, dict):
        limits = {
            k: node[k]
            for k in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum")
            if k in node
        }
        if limits and "description" in node:
            found.append((node["description"], limits))
        for child in node.values():
            _bounded_properties(child, found)
    elif isinstance(node, list):
        for child in node:
            _bounded_properties(child, found)
    return found


@pytest.mark.parametrize("key", sorted(BOUNDS))
def test_the_schema_names_each_bound_and_its_reason(scenario_schema, key):
    bound = BOUNDS[key]
    expected = {
        ("exclusiveMinimum" if bound.low_open else "minimum"): bound.low,
        ("exclusiveMaximum" if bound.high_open else "maximum"): bound.high,
    }
    found = _bounded_properties(scenario_schema, [])
    assert any(desc.startswith(bound.reason) and limits == expected for desc, limits in found), key


@pytest.mark.slow  # issue 22: not in make test-fast
def test_every_shipped_campaign_satisfies_the_printed_campaign_schema():
    schema = printed_schema("campaign")
    files = sorted((PROJECT_ROOT / "campaigns").glob("*.toml"))
    assert files
    for path in files:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        assert conforms(data, schema, schema) == [], path
    assert conforms(
        {"scenario": "x.toml", "parameters": {"a": [1]}, "sampler": {"kind": "halton"}},
        schema,
        schema,
    )
