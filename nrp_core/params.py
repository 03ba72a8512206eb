"""The shared base of the per-mode parameter dataclasses, and their one rule for options.

Each mode (full, partial, partial2partial, parts, puzzle) has one frozen dataclass derived
from :class:`Params`. A field is declared with :func:`param`, which carries its meaning, its
unit and its range; :meth:`Params.validate` checks every range, and the class docstring
lists every field (``help(FullParams)``).

Options arrive as a mapping of field names (``{"k_final": 60}``, a batch manifest's
options, keyword arguments). :meth:`Params.from_options` builds the dataclass from one;
ONE rule holds in every mode: a name that is not a field is an
:class:`~nrp_core.errors.NRPInputError` naming the unknown option(s), the mode and the
valid names.

The final spectral basis size has one name in every matching mode: the option ``k``
(:data:`BASIS_SIZE_OPTION`). It sets the field named by the class's ``BASIS_SIZE``
(``k_final`` in full mode, ``k_whole`` in partial mode and for the puzzle's pairwise maps);
a mode that solves no functional map (partial2partial, ``BASIS_SIZE_IGNORED``) accepts and
ignores it, so one ``--k`` works whatever mode ``auto`` picks. Modes without a basis size
option (parts, where ``k`` is the number of parts) treat ``k`` as unknown.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Mapping, TypeVar

import numpy as np

from nrp_core.errors import NRPInputError

#: the option name of the final spectral basis size, the same in every matching mode
BASIS_SIZE_OPTION = "k"

P = TypeVar("P", bound="Params")


def param(
    default: Any,
    doc: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    integer: bool = False,
    optional: bool = False,
    choices: tuple | None = None,
) -> Any:
    """A dataclass field with its documentation and range.

    ``doc``: meaning and unit; ``lo``/``hi``: bounds (closed unless ``lo_open``/``hi_open``),
    checked on a number and on every number of a tuple; ``integer``: whole numbers only;
    ``optional``: ``None`` is allowed (it turns the step off, as ``doc`` says); ``choices``:
    the allowed values of a string or flag field.
    """
    meta = {
        "doc": doc,
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "integer": integer,
        "optional": optional,
        "choices": choices,
    }
    return field(default=default, metadata=meta)


def _range_text(m: Mapping[str, Any]) -> str:
    """The range of a field as text: ``[0, 1)``, ``>= 1``, ``one of 'a', 'b'``, ``any``."""
    if m["choices"] is not None:
        text = "one of " + ", ".join(repr(c) for c in m["choices"])
    elif m["lo"] is not None and m["hi"] is not None:
        text = f"{'(' if m['lo_open'] else '['}{m['lo']:g}, {m['hi']:g}{')' if m['hi_open'] else ']'}"
    elif m["lo"] is not None:
        text = f"{'>' if m['lo_open'] else '>='} {m['lo']:g}"
    elif m["hi"] is not None:
        text = f"{'<' if m['hi_open'] else '<='} {m['hi']:g}"
    else:
        text = "any"
    if m["integer"]:
        text += ", whole numbers"
    if m["optional"]:
        text += ", or None"
    return text


def _numbers(value: Any) -> list | None:
    """The numbers a field value holds (a number, or a tuple/list of numbers), else None."""
    items = list(value) if isinstance(value, (tuple, list)) else [value]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
        return items
    if all(isinstance(v, (np.integer, np.floating)) for v in items):
        return [v.item() for v in items]
    return None


def documented(cls: type) -> type:
    """Class decorator: append one line per field (name, default, range, meaning) to ``cls.__doc__``."""
    lines = [(cls.__doc__ or "").rstrip(), "", "Fields (name = default, range: meaning):"]
    for f in fields(cls):
        m = f.metadata
        if "doc" in m:
            lines.append(f"    {f.name} = {f.default!r}, {_range_text(m)}: {m['doc']}")
    cls.__doc__ = "\n".join(lines) + "\n"
    return cls


@dataclass(frozen=True)
class Params:
    """Base of the per-mode parameter dataclasses (see the module docstring)."""

    #: the mode's name in messages (``full``, ``partial``, ...)
    MODE: ClassVar[str] = ""
    #: the function whose parameters these are, for messages
    FOR: ClassVar[str] = ""
    #: the field the option ``k`` sets, or None
    BASIS_SIZE: ClassVar[str | None] = None
    #: True when the mode accepts ``k`` without using it (no functional map is solved)
    BASIS_SIZE_IGNORED: ClassVar[bool] = False

    def __post_init__(self) -> None:
        self.validate()

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The field names, in declaration order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def unknown_options_error(cls, unknown) -> NRPInputError:
        """The one error for options that are not fields of this mode."""
        valid = list(cls.names())
        if cls.BASIS_SIZE is not None or cls.BASIS_SIZE_IGNORED:
            valid.append(BASIS_SIZE_OPTION)
        return NRPInputError(
            f"unknown {cls.MODE} parameter(s) {', '.join(repr(u) for u in sorted(unknown))} for {cls.FOR}. "
            f"Fix: use only the {cls.MODE} parameters: {', '.join(sorted(valid))}."
        )

    @classmethod
    def _fields_of(cls, options: Mapping[str, Any]) -> dict[str, Any]:
        """``options`` with the basis-size option ``k`` turned into this mode's field; unknown names raise."""
        opts = dict(options)
        if BASIS_SIZE_OPTION in opts and BASIS_SIZE_OPTION not in cls.names():
            if cls.BASIS_SIZE is not None:
                if cls.BASIS_SIZE in opts:
                    raise NRPInputError(
                        f"both {BASIS_SIZE_OPTION!r} and {cls.BASIS_SIZE!r} are given; in {cls.MODE} mode they "
                        f"name the same basis size. Fix: pass only one of them."
                    )
                opts[cls.BASIS_SIZE] = opts.pop(BASIS_SIZE_OPTION)
            elif cls.BASIS_SIZE_IGNORED:
                opts.pop(BASIS_SIZE_OPTION)
        unknown = set(opts) - set(cls.names())
        if unknown:
            raise cls.unknown_options_error(unknown)
        return opts

    @classmethod
    def from_options(cls: type[P], options: Mapping[str, Any] | None = None) -> P:
        """The parameters with ``options`` (a mapping of field names) over the defaults, validated."""
        if options is not None and not isinstance(options, Mapping):
            raise NRPInputError(
                f"{cls.MODE} parameters must be a mapping of names to values or a {cls.__name__}, "
                f"got {type(options).__name__}. Fix: pass e.g. {{'{cls.names()[0]}': ...}}."
            )
        return cls(**cls._fields_of(options or {}))

    @classmethod
    def resolve(cls: type[P], params: "P | Mapping[str, Any] | None", options: Mapping[str, Any] | None = None) -> P:
        """One parameter set from a ``params`` argument (None, this dataclass or a mapping) and
        keyword ``options`` (a mapping under the same rule, applied over ``params``)."""
        if isinstance(params, Params) and not isinstance(params, cls):
            raise NRPInputError(
                f"{type(params).__name__} given where {cls.MODE} parameters ({cls.__name__}) are needed. "
                f"Fix: pass a {cls.__name__} or a mapping of its field names."
            )
        if isinstance(params, cls):
            return params.replace(**options) if options else params
        if params is not None and not isinstance(params, Mapping):
            return cls.from_options(params)  # the error for a value that is neither
        return cls.from_options({**dict(params or {}), **dict(options or {})})

    def replace(self: P, **changes: Any) -> P:
        """A copy with ``changes`` (field names, or ``k`` for the basis size), validated."""
        return dataclasses.replace(self, **type(self)._fields_of(changes))

    def as_dict(self) -> dict[str, Any]:
        """``{field name: value}``, in declaration order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def validate(self: P) -> P:
        """Check every field against its declared range; returns ``self``."""
        for f in fields(self):
            m = f.metadata
            if "doc" not in m:
                continue
            value = getattr(self, f.name)
            if value is None:
                if not m["optional"]:
                    raise self._bad(f.name, value)
                continue
            if m["choices"] is not None:
                if value not in m["choices"]:
                    raise self._bad(f.name, value)
                continue
            if m["lo"] is None and m["hi"] is None and not m["integer"]:
                continue
            nums = _numbers(value)
            if nums is None:
                raise self._bad(f.name, value)
            for v in nums:
                if m["integer"] and (v != v or abs(v) == float("inf") or float(v) != int(v)):
                    raise self._bad(f.name, value)
                if v != v:  # NaN
                    raise self._bad(f.name, value)
                if m["lo"] is not None and not (v > m["lo"] if m["lo_open"] else v >= m["lo"]):
                    raise self._bad(f.name, value)
                if m["hi"] is not None and not (v < m["hi"] if m["hi_open"] else v <= m["hi"]):
                    raise self._bad(f.name, value)
        return self

    def _bad(self, name: str, value: Any) -> NRPInputError:
        f = next(f for f in fields(self) if f.name == name)
        return NRPInputError(
            f"{self.MODE} parameter {name}={value!r} is out of range ({_range_text(f.metadata)}: "
            f"{f.metadata['doc']}). Fix: pass a value in that range, or leave it at its default {f.default!r}."
        )
