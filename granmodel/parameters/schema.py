"""JSON schema of a Problem with the boundary kinds registered at run time."""
from __future__ import annotations

from typing import Annotated, Union

from pydantic import Field, create_model

from granmodel import registry
from granmodel.parameters.problem import Problem


def problem_json_schema() -> dict:
    models = tuple(registry.boundaries[name].Parameters for name in registry.boundaries)
    boundary = Annotated[Union[models], Field(discriminator="kind")] if len(models) > 1 else models[0]
    schema_model = create_model("Problem", __base__=Problem, boundary=(boundary, ...))
    return schema_model.model_json_schema()
