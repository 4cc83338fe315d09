"""JSON schema of a Problem config, with the models, closures and boundary kinds registered at run time.

The schema validates config files as written (``granmodel schema``; the test suite runs a JSON-Schema
validator over every shipped example): a closure may be a registered name or a full spec, the
boundary and the vibration are unions discriminated by ``kind`` (a vibration may omit it: its keys
decide, as :func:`granmodel.parameters.vibration._vibration_kind` does), numbers with units may be
strings ('2 mm', '40 Hz', '8 layers').  Every field carries a description.
"""
from __future__ import annotations

from typing import Annotated, Union

from pydantic import Field, create_model

from granmodel import registry
from granmodel.parameters.problem import Problem

SECTION_DESCRIPTIONS = {
    "closure": "constitutive closure: a registered name (granmodel list) or {name, radial_distribution, "
               "packing_limit}",
    "boundary": "the bumpy floor: kind (flat, square, skew or a plugin's) and its parameters",
    "vibration": "floor vibration, discriminated by kind: statistical (E, θ, φ, phases), harmonic "
                 "(frequency, amplitudes, phases; needs particles.diameter_m) or tensor (β directly); "
                 "without kind, the keys decide (beta -> tensor, frequency_hz -> harmonic, else statistical)",
}


def problem_json_schema() -> dict:
    """The JSON schema (draft 2020-12) of a Problem config with the registered plugins."""
    models = tuple(registry.boundaries[name].Parameters for name in registry.boundaries)
    boundary = Annotated[Union[models], Field(discriminator="kind")] if len(models) > 1 else models[0]
    schema_model = create_model("Problem", __base__=Problem, boundary=(boundary, ...))
    schema = schema_model.model_json_schema()
    props = schema["properties"]
    closure = props["closure"]
    props["closure"] = {"description": SECTION_DESCRIPTIONS["closure"], "default": closure.get("default"),
                        "anyOf": [{"type": "string", "enum": list(registry.closures)},
                                  {"$ref": closure["$ref"]}]}
    props["boundary"]["description"] = SECTION_DESCRIPTIONS["boundary"]
    vibration = props["vibration"]
    vibration["description"] = SECTION_DESCRIPTIONS["vibration"]
    kinds = {}
    for ref in vibration["oneOf"]:
        name = ref["$ref"].split("/")[-1]
        kinds[schema["$defs"][name]["properties"]["kind"]["const"]] = ref["$ref"]
    vibration["discriminator"] = {"propertyName": "kind", "mapping": kinds}
    if "model" in props:
        props["model"]["anyOf"][0]["enum"] = list(registry.models)
    return schema


def input_fields(schema: dict | None = None) -> list:
    """(dotted config path, description) of every leaf input field, for the quantities table."""
    schema = schema or problem_json_schema()
    defs = schema.get("$defs", {})
    out = []

    def resolve(node):
        return defs[node["$ref"].split("/")[-1]] if "$ref" in node else node

    def walk(node, prefix):
        for key, sub in resolve(node).get("properties", {}).items():
            path = f"{prefix}{key}"
            options = [resolve(sub)] + [resolve(s) for s in sub.get("oneOf", []) + sub.get("anyOf", [])]
            nested = [o for o in options if "properties" in o]
            if nested and key not in ("boundary", "vibration"):
                walk(nested[0], path + ".")
            elif nested:  # a union of sections: each kind's fields under its name
                for option in nested:
                    kind = option["properties"].get("kind", {}).get("const", option.get("title", ""))
                    walk(option, f"{path}[{kind}].")
            else:
                out.append((path, sub.get("description") or resolve(sub).get("description", "")))

    walk(schema, "")
    return out
