"""Shared input types and the base of every input model.

* :data:`Real`: a finite number (int, float or a NumPy real); booleans, strings, ``inf`` and ``NaN`` are
  rejected, so ``mass_holdup: true`` or ``mass_holdup: "5"`` is an error instead of m_t = 1 or 5.
* :func:`Dimensional` (unit): a finite number in that SI unit, or a string with units ('2 mm',
  '40 Hz', '9.81 m/s^2') converted by pint; a wrong dimension names the expected one.
* :data:`Integer`: a whole number (an integral float such as 32.0, e.g. from a sweep, is accepted
  exactly); booleans, strings and fractions are rejected.
* :data:`Phase`: a finite angle in degrees reduced *exactly* into (−360°, 360°) by ``math.fmod`` on the
  given float (1e20° → 280°); values already inside the interval are kept unchanged.
* :data:`StrictBool`: ``true``/``false`` only (not 0/1 or "yes").
* :class:`InputModel`: ``extra="forbid"`` with the nearest valid key suggested for an unknown one,
  and immutable (``frozen``): assigning to a field raises, so a validated Problem never holds an
  unchecked value; :meth:`granmodel.parameters.problem.Problem.replace` gives a validated copy.
"""
from __future__ import annotations

import difflib
import math
import numbers
import types
import typing
from collections import OrderedDict
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Strict, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from granmodel.memo import recall


def _kind(value: Any) -> str:
    return "a boolean" if isinstance(value, bool) else f"a {type(value).__name__}"


def _is_bool(value: Any) -> bool:
    return isinstance(value, bool) or type(value).__name__ == "bool_"  # Python or NumPy boolean


def _error(kind: str, message: str) -> PydanticCustomError:
    return PydanticCustomError(kind, message)  # no context: the message is kept verbatim


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _finite_float(value: Any) -> float:
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise _error("number_type", f"Input should be a number, got {_kind(value)} ({_shown(value)})")
    try:
        x = float(value)
    except (OverflowError, ValueError, TypeError):
        raise _error("finite_number", f"Input should be a finite number, got {_shown(value)}") from None
    if not math.isfinite(x):
        raise _error("finite_number", f"Input should be a finite number, got {_shown(value)}")
    return x


def real(value: Any) -> float:
    """A finite number as a float (the :data:`Real` check; each field states its own bounds)."""
    return _finite_float(value)


def integer(value: Any) -> int:
    """A whole number as an int (the :data:`Integer` check)."""
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise _error("int_type", f"Input should be a whole number, got {_kind(value)} ({_shown(value)})")
    if isinstance(value, numbers.Integral):
        n = int(value)
    else:
        x = _finite_float(value)
        if not x.is_integer():
            raise _error("int_from_float", f"Input should be a whole number, got {_shown(value)}")
        n = int(x)
    return n


def phase(value: Any) -> float:
    """A finite angle in degrees reduced exactly into (−360, 360) (the :data:`Phase` check)."""
    return math.fmod(_finite_float(value), 360.0)


Real = Annotated[float, BeforeValidator(real)]
Integer = Annotated[int, BeforeValidator(integer)]


def _in_unit(unit: str):
    """A Before-validator: a number in ``unit``, or a string / pint Quantity with units ('2 mm', '40 Hz')
    converted to ``unit`` (:func:`granmodel.units.dimensional`), then the :data:`Real` check."""
    from granmodel.units import dimensional

    def check(value):
        try:
            return real(dimensional(value, unit))
        except ValueError as exc:
            raise _error("quantity", str(exc)) from None

    return BeforeValidator(check, json_schema_input_type=float | str)


def Dimensional(unit: str):  # noqa: N802 - a type factory, used as a type
    """A finite number in ``unit`` (SI), also accepted as a string with units: Dimensional("m") takes
    0.002 or '2 mm'.  The field states its own bounds (in ``unit``)."""
    return Annotated[float, _in_unit(unit)]
Phase = Annotated[float, BeforeValidator(phase)]
StrictBool = Annotated[bool, Strict()]


# --- unknown keys: the nearest valid key --------------------------------------------------------------
def valid_keys(model: type[BaseModel]) -> list[str]:
    """The keys a config may give for ``model`` (aliases where a field has one)."""
    keys = []
    for name, field in model.model_fields.items():
        alias = field.validation_alias if isinstance(field.validation_alias, str) else field.alias
        keys.append(alias or name)
    return keys


def unknown_key_message(key: Any, keys: list[str], where: str = "") -> str:
    close = difflib.get_close_matches(str(key), keys, n=1, cutoff=0.6)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    return f"unknown key '{key}'{(' in ' + where) if where else ''}{hint} (valid keys: {', '.join(keys)})"


def _line_error(err: dict) -> dict:
    """An error of ``ValidationError.errors()`` as the input of ``from_exception_data`` (unchanged)."""
    detail = {"loc": err["loc"], "input": err.get("input")}
    try:
        ValidationError.from_exception_data("check", [{"type": err["type"], **detail,
                                                       **({"ctx": err["ctx"]} if "ctx" in err else {})}])
        return {"type": err["type"], **detail, **({"ctx": err["ctx"]} if "ctx" in err else {})}
    except (KeyError, TypeError, ValueError):  # a custom error type: keep its message verbatim
        return {"type": PydanticCustomError(err["type"], err["msg"]), **detail}


def hint_unknown_keys(exc: ValidationError, model: type[BaseModel], prefix: tuple = ()) -> ValidationError:
    """``exc`` with every 'extra inputs are not permitted' error directly under ``prefix`` (a location of
    fields of ``model``) replaced by one naming the key and the nearest valid key; ``exc`` itself when
    there is none."""
    errors = exc.errors()
    n = len(prefix)
    if not any(e["type"] == "extra_forbidden" and len(e["loc"]) == n + 1 and tuple(e["loc"][:n]) == prefix
               and not e["msg"].startswith("unknown key") for e in errors):
        return exc
    keys = valid_keys(model)
    out = []
    for e in errors:
        if e["type"] == "extra_forbidden" and len(e["loc"]) == n + 1 and tuple(e["loc"][:n]) == prefix \
                and not e["msg"].startswith("unknown key"):
            msg = unknown_key_message(e["loc"][-1], keys, model.__name__)
            out.append({"type": PydanticCustomError("extra_forbidden", msg), "loc": e["loc"], "input": e.get("input")})
        else:
            out.append(_line_error(e))
    return ValidationError.from_exception_data(exc.title, out)


# --- numbers of a model that is not an InputModel (a plugin's parameters) -------------------------
def _numeric_kind(annotation) -> str | None:
    union = typing.get_origin(annotation) in (typing.Union, types.UnionType)
    args = typing.get_args(annotation) if union else (annotation,)
    args = [a for a in args if a is not type(None)]
    if len(args) == 1 and args[0] is float:
        return "float"
    if len(args) == 1 and args[0] is int:
        return "int"
    return None


def screen_numbers(model: type[BaseModel], data: Any) -> Any:
    """``data`` for ``model`` with its plain ``float``/``int`` fields checked as :data:`Real` /
    :data:`Integer` (no booleans, strings, inf or NaN), for models declared outside granmodel's
    parameters (plugins) whose fields use the lax built-in types.  Raises ``ValidationError``."""
    if not isinstance(data, dict):
        return data
    out, errors = dict(data), []
    for name, field in model.model_fields.items():
        key = field.alias or name
        if key not in data or data[key] is None:
            continue
        kind = _numeric_kind(field.annotation)
        if kind is None:
            continue
        try:
            out[key] = real(data[key]) if kind == "float" else integer(data[key])
        except PydanticCustomError as err:
            errors.append({"type": err, "loc": (key,), "input": data[key]})
    if errors:
        raise ValidationError.from_exception_data(model.__name__, errors)
    return out


_JSON_KEYS: OrderedDict = OrderedDict()  # id → (model, its JSON): the most recent frozen models' keys
JSON_KEYS_KEPT = 64


def json_key(model: BaseModel) -> str:
    """``model.model_dump_json()``: the key of what is built from an input alone (a boundary's collision rule).
    Kept for the most recent frozen (immutable) models, so that the sections a sweep's problems share are
    dumped once, not once per point; a mutable model is dumped every time.  The entry holds the model, so its
    id is not reused while it is kept."""
    if not type(model).model_config.get("frozen"):
        return model.model_dump_json()
    return recall(_JSON_KEYS, id(model), lambda: (model, model.model_dump_json()), JSON_KEYS_KEPT,
                  valid=lambda found: found[0] is model)[1]


class InputModel(BaseModel):
    """Base of granmodel's input models: unknown keys are errors with a suggestion; immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="wrap")
    @classmethod
    def _suggest_keys(cls, data, handler):
        try:
            return handler(data)
        except ValidationError as exc:
            hinted = hint_unknown_keys(exc, cls)
            if hinted is exc:
                raise
            raise hinted from None

    def __setattr__(self, name: str, value: Any) -> None:
        if name in type(self).model_fields:
            msg = (f"{type(self).__name__} is immutable (a validated Problem never holds an unchecked value): "
                   f"use Problem.replace('<section>.{name}', value) for a validated copy")
            raise ValidationError.from_exception_data(type(self).__name__, [
                {"type": PydanticCustomError("frozen_instance", msg), "loc": (name,), "input": value}])
        super().__setattr__(name, value)

    def model_copy(self, *, update: dict | None = None, deep: bool = False):
        """A copy; with ``update`` the result is validated (pydantic's own copy would not check it)."""
        if not update:
            return super().model_copy(deep=deep)
        data = self.model_dump(by_alias=True)
        for key, value in update.items():
            field = type(self).model_fields.get(key)
            data[(field.alias or key) if field is not None else key] = value
        return type(self).model_validate(data)
