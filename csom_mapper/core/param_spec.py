"""The one way a parameter is declared: `param_spec` (a table entry) or `param_field` (a field
of a frozen dataclass), both giving a `ParamSpec`.

A spec holds everything that is said of a parameter once: type, default, range or choices,
help text, read-only flag and who reads it. The ROS parameter descriptors, config/mapper.yaml,
the nodes' --help and `csom replay`'s options are made from specs; `ParamSpec.check` is the
one range check. The core's CsomParams, the pipeline's pose filter parameters and settings,
msg_defs' assembler options and sim_node's parameters are all declared here.
"""

from __future__ import annotations

import array
import builtins
import dataclasses
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

__all__ = ['ParamSpec', 'ParamValue', 'check_fields', 'field_specs', 'param_field',
           'param_spec', 'spec_field']

ParamValue = int | float | str
"""The value of a CSOM parameter once checked: int, float or str as its field says."""

# The key of a parameter field's spec in its dataclass field's metadata.
_SPEC = 'csom_mapper.param_spec'


class ParamSpec(NamedTuple):
    """What a parameter is and what it may be: enough for a ROS ParameterDescriptor.

    `type` is bool, int, float, str, or list (of `item`: str or float); `low` and `high`
    bound a number (None: unbounded on that side), `choices` a string. `read_only`: fixed
    for a run (a live change is refused). `scope` says who reads it: 'csom' (CsomParams);
    csom_mapper.pipeline.settings adds 'session' and 'node', sim_node 'sim'.
    """

    name: str
    type: type
    # Any: a setting's default is a bool, number, string, tuple or None as its `type` says;
    # the spec itself is what checks it (`check`)
    default: Any
    low: float | None
    high: float | None
    low_open: bool
    description: str
    choices: tuple[str, ...] = ()
    read_only: bool = False
    scope: str = 'csom'
    item: builtins.type | None = None

    def allowed(self) -> str:
        """The allowed values in words, for error messages."""
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.type is list:
            return 'a list of ' + {str: 'strings', float: 'numbers'}[self.item or str]
        if self.type is bool:
            return 'true or false'
        if self.type is str:
            return 'a string'
        kind = 'an integer' if self.type is int else 'a number'
        if self.low is None:
            return kind
        if self.high is None:
            return f'{">" if self.low_open else ">="} {self.low:g}'
        left = '(' if self.low_open else '['
        return f'{kind} in {left}{self.low:g}, {self.high:g}]'

    def check(self, value: Any) -> Any:
        """The value converted to the parameter's type (a list becomes a tuple), or
        ValueError naming the parameter and what it may be."""
        bad = ValueError(f'{self.name} must be {self.allowed()}, got {value!r}')
        try:
            if self.type is list:
                if isinstance(value, str) or not isinstance(value, (Sequence, array.array)):
                    raise TypeError
                return tuple(_scalar(self.item or str, v) for v in value)
            value = _scalar(self.type, value)
        except TypeError:
            raise bad from None
        if self.choices and value not in self.choices:
            raise bad
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            raise bad
        if self.high is not None and value > self.high:
            raise bad
        return value


def param_spec(name: str, default: Any, description: str, *, low: float | None = None,
               high: float | None = None, low_open: bool = False,
               choices: tuple[str, ...] = (), read_only: bool = False, scope: str = 'csom',
               kind: type | None = None, item: type | None = None) -> ParamSpec:
    """A parameter's spec; its type is its default's (a tuple: a list of its first item's
    type). A default of None (unset unless given) needs `kind`, and `item` for a list."""
    if kind is None:
        kind, item = (list, type(default[0])) if isinstance(default, tuple) else (
            type(default), None)
    return ParamSpec(name=name, type=kind, default=default, low=low, high=high,
                     low_open=low_open, description=description, choices=choices,
                     read_only=read_only, scope=scope, item=item)


def spec_field(spec: ParamSpec) -> Any:
    """A dataclass field declared by a spec: the spec's default, and the spec (renamed after
    the field by `field_specs`) in the field's metadata."""
    return dataclasses.field(default=spec.default, metadata={_SPEC: spec})


def param_field(default: Any, description: str, **facts: Any) -> Any:
    """A dataclass field that is a parameter, declared as `param_spec` declares one (the
    field gives the name): `x: float = param_field(0.5, 'what x is', low=0.0)`."""
    return spec_field(param_spec('', default, description, **facts))


def field_specs(cls: type) -> tuple[ParamSpec, ...]:
    """The specs of a dataclass's parameter fields, named after them, in field order.

    A field's annotation must name its spec's type (`float` for a float default): the
    dataclass and its spec cannot disagree. Made once per class.
    """
    specs = _FIELD_SPECS.get(cls)
    if specs is None:
        out = []
        for f in dataclasses.fields(cls):
            spec = f.metadata.get(_SPEC)
            if spec is not None:
                assert str(f.type) == spec.type.__name__, (cls.__name__, f.name, f.type)
                out.append(spec._replace(name=f.name))
        specs = _FIELD_SPECS[cls] = tuple(out)
    return specs


_FIELD_SPECS: dict[type, tuple[ParamSpec, ...]] = {}


def check_fields(obj: Any) -> None:
    """Each parameter field of a frozen dataclass set to its value as checked by its spec
    (converted: an int given for a float becomes a float); ValueError names the first bad
    one. For `__post_init__`."""
    for spec in field_specs(type(obj)):
        object.__setattr__(obj, spec.name, spec.check(getattr(obj, spec.name)))


def _scalar(kind: type, value: Any) -> Any:
    """`value` as `kind` (bool, str, int, or a finite float); TypeError when it is not one."""
    if kind is bool or kind is str:
        if not isinstance(value, kind):
            raise TypeError
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError
    if kind is int:
        if isinstance(value, float) and not value.is_integer():  # also inf and nan
            raise TypeError
        return int(value)
    try:
        value = float(value)
    except OverflowError:  # an int beyond float (10**400 from a JSON file)
        raise TypeError from None
    if not math.isfinite(value):
        raise TypeError
    return value
