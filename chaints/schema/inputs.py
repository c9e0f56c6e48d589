"""Input files into validated models: one reader, and one line for every error.

Case, study and fit files are pydantic models derived from :class:`InputModel`:
:meth:`InputModel.read` reads a YAML file (:mod:`chaints._util.yamlfile`, which
turns every read or parse failure into one line) and validates it,
:meth:`InputModel.parse` validates a mapping given in Python. A failed
validation is one :class:`~chaints.errors.InputError` line (:func:`describe`)::

    SOURCE: key 'a.b.c': value V is not allowed: RULE

An unknown key lists the allowed ones; a missing key says what the mapping
needs (:attr:`InputModel.needs`). Validators refuse a value with :func:`refuse`
(the rule, and the key below the one validated if the rule is about a part of
it), a key of a free mapping (a sweep's case keys, say) with :func:`unknown`,
and check a mapping against another model with :func:`nested`, which keeps the
error's place; any other ``ValueError`` a validator raises is a whole message,
passed on as it is.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import NoneType, UnionType
from typing import Annotated, Any, ClassVar, TypeVar, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Tag, ValidationError
from pydantic_core import ErrorDetails, PydanticCustomError

from .._util.yamlfile import read_yaml_text
from ..errors import InputError

M = TypeVar("M", bound="InputModel")

#: the bounds pydantic checks (``Field(gt=...)`` ...) as the rules say them
BOUNDS = {
    "greater_than": "> {gt}",
    "greater_than_equal": ">= {ge}",
    "less_than": "< {lt}",
    "less_than_equal": "<= {le}",
}
#: pydantic's strict type errors as the rules say them
TYPES = {
    "bool_type": "must be true or false",
    "int_type": "must be an integer",
    "float_type": "must be a number",
    "string_type": "must be text",
    "finite_number": "must be a finite number (not .inf or .nan)",
}
_NO_VALUE = object()


class InputModel(BaseModel):
    """A mapping a user writes: a case, study or fit file, or a part of one.

    Strictly typed (an integer key takes no 2.5 and no true, a text key no
    number), unknown keys refused, frozen, and no ``.inf`` or ``.nan`` for a
    float.
    """

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)

    #: what the mapping is, in messages: "case", "study", "fit" (also the default source)
    kind: ClassVar[str] = "input"
    #: what a mapping of this kind needs, said when a required key is missing
    needs: ClassVar[str] = ""

    @classmethod
    def parse(cls: type[M], data: Any, *, source: str | None = None, **context: Any) -> M:
        """Validate ``data`` (a mapping of keys to values) into this model.

        Parameters
        ----------
        data
            The mapping, as read from a file or given in Python.
        source
            What the error line starts with: the file's path (default: :attr:`kind`).
        **context
            Handed to the validators (``pydantic``'s validation context), e.g. the
            folder relative paths are taken from (``base_dir``).

        Returns
        -------
        InputModel
            The validated model.

        Raises
        ------
        InputError
            The first error, in one line: ``SOURCE: key 'a.b': value V is not allowed: RULE``.
        """
        source = cls.kind if source is None else source
        try:
            return cls.model_validate(data, context={"source": source, **context})
        except ValidationError as err:
            raise InputError(f"{source}: {describe(err, cls)}") from None

    @classmethod
    def read(
        cls: type[M],
        path: str | Path,
        *,
        overrides: Mapping[str, Any] | None = None,
        **context: Any,
    ) -> M:
        """Read a YAML file and validate it into this model (:meth:`parse`).

        Parameters
        ----------
        path
            The file. Its folder (``base_dir``), stem (``name``) and text (``text``)
            join the validation context.
        overrides
            Keys that win over the file's.
        **context
            More validation context (e.g. an ``output`` folder given on the command line).

        Returns
        -------
        InputModel
            The validated model.

        Raises
        ------
        InputError
            The file cannot be read, is not YAML, is empty, or does not validate: one
            line starting with the path.
        """
        path = Path(path)
        data, text = read_yaml_text(path)
        if data is None or (isinstance(data, Mapping) and not data):
            raise InputError(f"{path}: empty {cls.kind} file: {cls.needs}")
        if overrides and isinstance(data, Mapping):
            data = {**data, **overrides}
        return cls.parse(
            data, source=str(path), base_dir=path.parent, name=path.stem, text=text, **context
        )


def refuse(rule: str, *, key: str = "", value: Any = _NO_VALUE) -> PydanticCustomError:
    """The error a validator raises for a value it does not allow, naming the ``rule``.

    Parameters
    ----------
    rule
        What is allowed (or what is wrong), e.g. ``"needs min < max"``.
    key
        Where, below the place being validated (dotted: ``"ranges.n.min"``);
        default: that place.
    value
        The value refused; default: the input being validated.

    Returns
    -------
    PydanticCustomError
        To be raised; :func:`describe` makes the line.
    """
    ctx: dict[str, Any] = {"rule": rule, "key": tuple(key.split(".")) if key else ()}
    if value is not _NO_VALUE:
        ctx["value"] = value
    return PydanticCustomError("refused", "{rule}", ctx)


def unknown(key: Any, value: Any, allowed: Any, why: str = "unknown key") -> PydanticCustomError:
    """The error for ``key`` of a free mapping (case keys of a sweep, say) that is not allowed.

    Parameters
    ----------
    key, value
        The key given and its value.
    allowed
        The keys allowed there (an iterable of names).
    why
        What is wrong with the key (default: it is unknown).

    Returns
    -------
    PydanticCustomError
        To be raised; :func:`describe` makes the line, listing ``allowed``.
    """
    ctx = {"key": (str(key),), "value": value, "why": why, "allowed": ", ".join(allowed)}
    return PydanticCustomError("unknown_key", "{why}", ctx)


def nested(model: type[BaseModel], value: Any, *, key: str = "") -> Any:
    """``value`` validated as ``model``; its error, if any, keeps its place below ``key``.

    A mapping kept as given but checked against another model (a study's
    ``base``, checked as a case) validates through this.

    Parameters
    ----------
    model
        The model to validate ``value`` with.
    value
        The mapping.
    key
        Where ``value`` is, below the place being validated (default: that place).

    Returns
    -------
    BaseModel
        The validated ``model``.

    Raises
    ------
    PydanticCustomError
        The first error of the validation, for :func:`describe`.
    """
    try:
        return model.model_validate(value)
    except ValidationError as err:
        where = tuple(key.split(".")) if key else ()
        ctx = {"model": model, "error": err.errors()[0], "key": where, "line": describe(err, model)}
        raise PydanticCustomError("nested", "{line}", ctx) from None


def describe(error: ValidationError, model: type[BaseModel]) -> str:
    """The first error of a validation of ``model`` in one line, without the source.

    Parameters
    ----------
    error
        What :meth:`~pydantic.BaseModel.model_validate` raised.
    model
        The model validated.

    Returns
    -------
    str
        ``key 'a.b.c': value V is not allowed: RULE``; ``key 'a.b': unknown key (value
        V); allowed keys: ...``; or a validator's own message.
    """
    return _describe(error.errors()[0], model, ())


def _describe(err: ErrorDetails | Mapping[str, Any], model: Any, prefix: tuple[Any, ...]) -> str:
    parts, holder, expected = _walk(model, err["loc"])
    loc = (*prefix, *parts)
    kind = err["type"]
    ctx = err.get("ctx") or {}
    value = err.get("input")
    if kind == "nested":
        return _describe(ctx["error"], ctx["model"], (*loc, *ctx["key"]))
    if kind == "refused":
        loc += tuple(ctx.get("key", ()))  # a schema-built context has none (pydantic < 2.11)
        return _line(loc, ctx.get("value", value), ctx["rule"])
    if kind == "unknown_key":
        loc += ctx["key"]
        rule = f"{ctx['why']} (value {ctx['value']!r}); allowed keys: {ctx['allowed']}"
        return _line(loc, _NO_VALUE, rule)
    if kind == "extra_forbidden":
        allowed = ", ".join(holder.model_fields) if _is_model(holder) else ""
        return _line(loc, _NO_VALUE, f"unknown key (value {value!r}); allowed keys: {allowed}")
    if kind == "missing":
        needs = f": {holder.needs}" if _is_model(holder) and holder.needs else ""
        rule = f"missing '{loc[-1]}'{needs}"
        # the value is the mapping that lacks the key; a file's own mapping goes unsaid
        return _line(loc[:-1], value if loc[:-1] else _NO_VALUE, rule)
    if kind == "value_error":
        # our own validators' messages say what is wrong in full
        return _line(loc, _NO_VALUE, str(ctx.get("error", err["msg"])))
    if kind in ("model_type", "dict_type"):
        keys = f" with keys {', '.join(expected.model_fields)}" if _is_model(expected) else ""
        if not loc:
            return f"expected a mapping{keys}, got {type(value).__name__}"
        return _line(loc, value, f"must be a mapping{keys}")
    if kind in TYPES:
        return _line(loc, value, TYPES[kind])
    if kind in BOUNDS:
        return _line(loc, value, "must be " + BOUNDS[kind].format(**ctx))
    if kind == "literal_error":
        return _line(loc, value, f"must be one of {ctx.get('expected')}")
    msg = str(err["msg"])
    return _line(loc, value, msg[:1].lower() + msg[1:])


def _line(loc: tuple[Any, ...], value: Any, rule: str) -> str:
    """``key 'a.b': value V is not allowed: rule`` (no value: ``key 'a.b': rule``)."""
    where = ""
    if loc:
        name = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc).lstrip(".")
        where = f"key '{name}': "
    if value is _NO_VALUE:
        return where + rule
    return f"{where}value {value!r} is not allowed: {rule}"


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _strip(tp: Any) -> Any:
    """``tp`` without ``Annotated`` and without ``None`` in an optional."""
    while True:
        if get_origin(tp) is Annotated:
            tp = get_args(tp)[0]
        elif get_origin(tp) in (Union, UnionType) and NoneType in get_args(tp):
            rest = [a for a in get_args(tp) if a is not NoneType]
            tp = rest[0] if len(rest) == 1 else Union[tuple(rest)]  # noqa: UP007
        else:
            return tp


def _tagged(union: Any, tag: Any) -> Any:
    """The member of a discriminated ``union`` whose ``Tag`` is ``tag`` (None: no such)."""
    for member in get_args(union):
        if get_origin(member) is Annotated:
            if any(isinstance(m, Tag) and m.tag == tag for m in member.__metadata__):
                return member
    return None


def _walk(model: Any, loc: tuple[Any, ...]) -> tuple[tuple[Any, ...], Any, Any]:
    """Follow pydantic's error location ``loc`` through the types of ``model``.

    Returns the location as the user wrote it (without the tags pydantic puts
    in for a member of a discriminated union, nor its ``[key]`` for a key that
    is itself wrong), the model holding the last key (for the allowed keys and
    what it needs) and the type expected at the location.
    """
    parts: list[Any] = []
    holder: Any = model
    tp: Any = model
    for part in loc:
        tp = _strip(tp)
        if part == "[key]":  # the key just named is itself wrong (e.g. not text)
            continue
        if _is_model(tp):
            holder = tp
            field = tp.model_fields.get(part) if isinstance(part, str) else None
            tp = None if field is None else field.annotation
            part = str(part)  # a key (a YAML key may be a number), not a list's index
        elif get_origin(tp) in (Union, UnionType) and (member := _tagged(tp, part)) is not None:
            tp = member
            continue
        elif get_origin(tp) is dict:
            tp = get_args(tp)[1]
            part = str(part)  # a key, not a list's index
        elif get_origin(tp) in (list, tuple):
            tp = get_args(tp)[0] if get_args(tp) else None
        else:
            tp = None
        parts.append(part)
    return tuple(parts), holder, _strip(tp)
