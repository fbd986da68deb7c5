"""Variables other than 64-bit floats, carried through the master's float row.

The master exchanges and records one row of float64 values per communication point. An
FMU's Integer, Enumeration and Boolean variables (FMI 2.0), and Float32, Int8..Int64,
UInt8..UInt64, Enumeration and Boolean ones (FMI 3.0), travel in that row too: a Boolean as
0.0 or 1.0, an integer as its value -- exact up to 2**53 (an Int64 or UInt64 beyond that
loses its low bits in the row; the standard's other integers always fit). Each component
reads and writes them with the FMU's own typed calls (:class:`TypedTransfer`), the Float64
ones through its fast prebuilt path; the recording gives every column back its type
(:data:`PANDAS_DTYPES`: pandas ``Int64``, ``boolean``, ``category`` for an Enumeration,
``string``). A String travels as its code in :data:`STRINGS` (dictionary encoding: one
append-only table per process, so a String input decodes what another component's output
encoded); the strings of external FMUs are recorded and connected that way, while the
catalogue models' String outputs (the self-learning controllers' rule bases, kilobytes each)
stay out of the row (:meth:`cosim.engine.components.Component.record_strings`); every
component's final String values are also the run's ``text_outputs``.
Binary variables (FMI 3.0) are neither connected nor recorded.

A connection joins variables of one kind (:func:`connection_kind`): Real with Float32,
integers of any width with each other, Enumeration with Enumeration, Boolean with Boolean,
String with String; an Integer or Enumeration output drives a Real input only where the
connection says ``convert = true``.
"""
from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["PANDAS_DTYPES", "ROW_TYPES", "STRINGS", "StringTable", "TypedTransfer", "connection_kind", "typed_frame"]

ROW_TYPES = ("Real", "Float32", "Integer", "Enumeration", "Boolean", "String")
"""Variable types (the FMI 2.0 vocabulary of :class:`cosim.adapter.layout.VariableSpec`; FMI 3.0
types as :func:`cosim.engine.fmu_info.read_fmu` maps them) carried in the master's row."""

PANDAS_DTYPES = {"Integer": "Int64", "Enumeration": "category", "Boolean": "boolean", "String": "string"}
"""The pandas dtype a recorded column of each non-float type gets (Real, Float32: float64)."""

_KINDS = {"Real": "Real", "Float32": "Real", "Integer": "Integer", "Enumeration": "Enumeration",
          "Boolean": "Boolean", "String": "String"}


class StringTable:
    """Strings by code (a float in the row): :meth:`code` gives a string's, :meth:`text` a
    code's string; codes are never reused, so a recorded code stays valid in the process."""

    def __init__(self) -> None:
        self._codes: dict[str, int] = {}
        self._texts: list[str] = []

    def code(self, text: str | bytes | None) -> float:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        text = "" if text is None else text
        code = self._codes.get(text)
        if code is None:
            code = self._codes[text] = len(self._texts)
            self._texts.append(text)
        return float(code)

    def text(self, code: float) -> str:
        return self._texts[int(code)]

    def decode(self, codes: np.ndarray) -> list[str | None]:
        """The strings of ``codes`` (NaN, a row not reached: None)."""
        return [None if math.isnan(c) else self._texts[int(c)] for c in codes]


STRINGS = StringTable()
"""The process's string table (:class:`StringTable`)."""


def connection_kind(variable_type: str) -> str:
    """What a connection must match: ``"Real"``, ``"Integer"``, ``"Enumeration"``,
    ``"Boolean"`` or ``"String"`` (the type itself for anything else)."""
    return _KINDS.get(variable_type, variable_type)


def _call_name(fmi_type: str, fmi_version: str) -> str:
    """The fmpy getter/setter suffix for a variable of ``fmi_type`` (its modelDescription type)."""
    if fmi_version == "2.0":
        return "Integer" if fmi_type in ("Integer", "Enumeration") else fmi_type
    return "Int64" if fmi_type == "Enumeration" else fmi_type


class TypedTransfer:
    """Reads or writes the named variables of an fmpy FMU instance by position in a float vector.

    Parameters
    ----------
    fmu : fmpy FMU2Slave, FMU2Model, FMU3Slave or FMU3Model
        The instantiated FMU.
    description : fmpy ModelDescription
    names : sequence of str
        The variables, in the vector's order: scalars, or elements of FMI 3.0 arrays
        (``"A[1,2]"``, :func:`cosim.engine.fmu_info.read_fmu` names them).
    variables : dict of str to VariableSpec
        The component's variables (an array element: the array's value reference, its
        ``owner`` and its row-major ``index``).

    Attributes
    ----------
    float_names : list of str
        The scalar Float64 (FMI 2.0: Real) variables, for the caller's fast path, in order.
    float_positions : numpy.ndarray or None
        Their positions in the vector; None when every variable is a scalar Float64 (the
        vector is theirs as it is).
    """

    def __init__(self, fmu: Any, description: Any, names: Sequence[str], variables: dict[str, Any]) -> None:
        declared = {v.name: v for v in description.modelVariables}
        version = "2.0" if description.fmiVersion == "2.0" else "3.0"
        sizes: dict[str, int] = {}
        for spec in variables.values():
            sizes[spec.owner] = sizes.get(spec.owner, 0) + 1
        self.float_names: list[str] = []
        float_positions: list[int] = []
        # call -> value reference -> [array size, [(element index, vector position)]]
        groups: dict[str, dict[int, list[Any]]] = {}
        for position, name in enumerate(names):
            spec = variables[name]
            variable = declared.get(name) or declared[spec.owner]  # a scalar, or the array holding it
            array = bool(getattr(variable, "dimensions", None))
            if variable.type in ("Real", "Float64") and not array:
                self.float_names.append(name)
                float_positions.append(position)
                continue
            call = _call_name(variable.type, version)
            item = groups.setdefault(call, {}).setdefault(spec.value_reference, [sizes[spec.owner] if array else 1, []])
            item[1].append((spec.index if array else 0, position))
        self.float_positions = None if len(self.float_names) == len(names) else np.array(float_positions, dtype=int)
        self._groups = [_Group(_raw_getter(fmu, call, version, list(items), sum(i[0] for i in items.values()))
                               or getattr(fmu, f"get{call}"), getattr(fmu, f"set{call}"), _converter(call),
                               version == "3.0", items) for call, items in groups.items()]

    @property
    def typed(self) -> bool:
        """Whether any variable is not a scalar Float64."""
        return bool(self._groups)

    def read_into(self, vector: np.ndarray) -> None:
        """Get the variables other than scalar Float64 into their positions of ``vector``."""
        for group in self._groups:
            vector[group.positions] = group.get_all()[group.flat]

    def write_from(self, vector: np.ndarray, only: np.ndarray | None = None) -> None:
        """Set the variables other than scalar Float64 from their positions of ``vector``
        (Booleans: nonzero is true; integers rounded; an array whole, its elements not in
        the vector kept as they are); with ``only`` (a boolean mask over the positions),
        the variables it marks."""
        for group in self._groups:
            group.put_from(vector, only)


class _Group:
    """The variables of one getter/setter pair (``getInt32``/``setInt32``), scalars and arrays."""

    def __init__(self, get: Any, put: Any, convert: Any, sized: bool, items: dict[int, list[Any]]) -> None:
        self.get, self.put, self.convert, self.sized = get, put, convert, sized
        self.string = convert == STRINGS.text  # codes in the row, strings in the FMU
        self.refs = list(items)
        self.sizes = [size for size, _ in items.values()]
        starts = np.cumsum([0] + self.sizes[:-1])
        self.flat = np.array([start + k for start, (_, elements) in zip(starts, items.values()) for k, _ in elements],
                             dtype=int)
        self.positions = np.array([p for _, elements in items.values() for _, p in elements], dtype=int)
        self.complete = len(self.flat) == sum(self.sizes)
        self.item_of = np.repeat(np.arange(len(self.refs)), [len(elements) for _, elements in items.values()])
        self.starts = starts

    def get_all(self) -> np.ndarray:
        if isinstance(self.get, _RawGetter):
            return self.get()
        values = self.get(self.refs, sum(self.sizes)) if self.sized else self.get(self.refs)
        if self.string:
            return np.array([STRINGS.code(v) for v in values], dtype=float)
        return np.asarray(values, dtype=float)

    def put_from(self, vector: np.ndarray, only: np.ndarray | None) -> None:
        chosen = np.arange(len(self.refs))
        if only is not None:
            chosen = np.unique(self.item_of[only[self.positions]])
            if not len(chosen):
                return
        flat = self.get_all() if not self.complete else np.empty(sum(self.sizes))
        flat[self.flat] = vector[self.positions]
        refs = [self.refs[i] for i in chosen]
        values = np.concatenate([flat[self.starts[i]: self.starts[i] + self.sizes[i]] for i in chosen])
        self.put(refs, [self.convert(v) for v in values])


_CTYPES = {"Integer": ctypes.c_int, "Float32": ctypes.c_float, "Float64": ctypes.c_double,
           "Int8": ctypes.c_int8, "UInt8": ctypes.c_uint8, "Int16": ctypes.c_int16, "UInt16": ctypes.c_uint16,
           "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32, "Int64": ctypes.c_int64, "UInt64": ctypes.c_uint64}


class _RawGetter:
    """``fmi2GetInteger`` / ``fmi3GetInt32`` ... straight through ctypes into a preallocated
    buffer (fmpy's wrappers build their arrays on every call: 10 µs a read)."""

    def __init__(self, function: Any, instance: Any, name: str, refs: list[int], ctype: Any, total: int,
                 sized: bool) -> None:
        self.function, self.instance, self.name, self.sized = function, instance, name, sized
        self.refs = (ctypes.c_uint32 * len(refs))(*refs)
        self.count, self.total = len(refs), total
        self.buffer = (ctype * total)()
        self.view = np.ctypeslib.as_array(self.buffer)

    def __call__(self) -> np.ndarray:
        from fmpy.fmi1 import FMICallException

        if self.sized:
            status = self.function(self.instance, self.refs, self.count, self.buffer, self.total)
        else:
            status = self.function(self.instance, self.refs, self.count, self.buffer)
        if status > 1:
            raise FMICallException(self.name, status)
        return self.view.astype(float)


def _raw_getter(fmu: Any, call: str, version: str, refs: list[int], total: int) -> _RawGetter | None:
    """A :class:`_RawGetter` for the getter of ``call``; None for Strings (fmpy's wrapper
    decodes them) or where the FMU is not an fmpy instance with a DLL."""
    ctype = _CTYPES.get(call)
    if call == "Boolean":  # fmi2Boolean is an int, fmi3Boolean a bool
        ctype = ctypes.c_int if version == "2.0" else ctypes.c_bool
    dll, instance = getattr(fmu, "dll", None), getattr(fmu, "component", None)
    if ctype is None or dll is None or instance is None:
        return None
    name = f"fmi{version[0]}Get{call}"
    function = getattr(dll, name)
    function.restype = ctypes.c_int
    return _RawGetter(function, ctypes.c_void_p(instance), name, refs, ctype, total, version == "3.0")


def _converter(call: str) -> Any:
    """Python value of a row entry for a setter: bool (nonzero is true), float or int (rounded)."""
    if call == "Boolean":
        return lambda v: bool(v != 0)
    if call == "String":
        return STRINGS.text
    if call.startswith("Float"):
        return float
    return lambda v: round(v)


def typed_frame(frame: Any, types: dict[str, str]) -> Any:
    """``frame`` (float columns) with each column of ``types`` given its dtype
    (:data:`PANDAS_DTYPES`; NaN, a row not reached, becomes ``<NA>``)."""
    import pandas as pd

    frame = frame.copy()
    for column, kind in types.items():
        if column not in frame or kind not in PANDAS_DTYPES:
            continue
        values = frame[column]
        if kind == "Boolean":
            numbers = values.to_numpy(dtype=float)
            flags = pd.array(numbers != 0, dtype="boolean")
            flags[np.isnan(numbers)] = pd.NA
            frame[column] = flags
        elif kind == "String":
            frame[column] = pd.array(STRINGS.decode(values.to_numpy(dtype=float)), dtype="string")
        else:
            integers = values.round().astype("Int64")  # NaN -> <NA>
            frame[column] = integers.astype("category") if kind == "Enumeration" else integers
    return frame
