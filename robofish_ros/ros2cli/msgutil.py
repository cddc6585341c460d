"""Message types, YAML/CSV rendering and YAML -> message filling, without rosidl_runtime_py.

Everything here works from what the generated Python classes carry themselves:
``get_fields_and_field_types()`` maps each field to a type string such as ``double``,
``string<=10``, ``double[36]``, ``sequence<int32>``, ``sequence<int32, 5>``,
``geometry_msgs/Pose`` or ``sequence<geometry_msgs/Point>``.
"""

import array
import importlib
import re
import sys
from dataclasses import dataclass

import yaml

from robofish_ros.bag.metadata import full_type_name

DEFAULT_TRUNCATE_LENGTH = 128

_FLOAT_TYPES = {"float", "double", "long double", "float32", "float64"}
_INT_TYPES = {"int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "octet"}


# --------------------------------------------------------------------------------------------
# type names and classes
# --------------------------------------------------------------------------------------------
def split_type_name(name):
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``(pkg, Type)``; ValueError otherwise."""
    parts = name.strip("/").split("/")
    if len(parts) == 2:
        pkg, typ = parts
    elif len(parts) == 3 and parts[1] == "msg":
        pkg, _, typ = parts
    else:
        raise ValueError(f"'{name}' is not a message type (expected pkg/msg/Type or pkg/Type)")
    if not pkg or not typ:
        raise ValueError(f"'{name}' is not a message type (expected pkg/msg/Type or pkg/Type)")
    return pkg, typ


def get_message_class(name):
    """Import the generated class of ``pkg/msg/Type`` (or ``pkg/Type``); ValueError if absent."""
    pkg, typ = split_type_name(name)
    try:
        module = importlib.import_module(f"{pkg}.msg")
        cls = getattr(module, typ)
    except (ImportError, AttributeError):
        raise ValueError(f"The message type '{name}' is not available") from None
    if not hasattr(cls, "get_fields_and_field_types"):
        raise ValueError(f"'{name}' is not a message type")
    return cls


def is_message(value):
    return hasattr(type(value), "get_fields_and_field_types")


@dataclass(frozen=True)
class FieldType:
    """A parsed field type string."""

    base: str  # 'double', 'string', 'geometry_msgs/Point', ...
    kind: str  # 'scalar', 'array' (fixed size), 'sequence' (bounded or not)
    size: int | None = None  # array size or sequence bound

    @property
    def is_message(self):
        return "/" in self.base

    def base_display(self):
        """The element type as ros2cli names it in abbreviations (``geometry_msgs/msg/Point``)."""
        if self.is_message:
            pkg, typ = split_type_name(self.base)
            return f"{pkg}/msg/{typ}"
        return self.base


_SEQUENCE = re.compile(r"^sequence<\s*(?P<base>[^,>]+?)\s*(,\s*(?P<bound>\d+)\s*)?>$")
_ARRAY = re.compile(r"^(?P<base>.+)\[(?P<size>\d+)\]$")


def parse_field_type(text):
    text = text.strip()
    m = _SEQUENCE.match(text)
    if m:
        bound = m.group("bound")
        return FieldType(_strip_bound(m.group("base")), "sequence", int(bound) if bound else None)
    m = _ARRAY.match(text)
    if m:
        return FieldType(_strip_bound(m.group("base")), "array", int(m.group("size")))
    return FieldType(_strip_bound(text), "scalar")


def _strip_bound(base):
    # 'string<=10' -> 'string'
    return base.split("<=", 1)[0].strip()


def field_types(msg_or_cls):
    """Ordered ``{field: FieldType}`` of a message class or instance."""
    return {k: parse_field_type(v) for k, v in msg_or_cls.get_fields_and_field_types().items()}


# --------------------------------------------------------------------------------------------
# message -> plain data (YAML / CSV)
# --------------------------------------------------------------------------------------------
def _abbreviation(value, ftype):
    name = ftype.base_display()
    if ftype.kind == "array":
        return f"<array type: {name}[{ftype.size}]>"
    if ftype.size is not None:
        return f"<sequence type: {name}[{ftype.size}], length: {len(value)}>"
    return f"<sequence type: {name}, length: {len(value)}>"


def is_sequence(value):
    return isinstance(value, (list, tuple, array.array)) or type(value).__name__ == "ndarray"


def to_plain(value, *, ftype=None, truncate_length=None, no_arr=False, no_str=False):
    """A message field (or a whole message) as plain Python data: dict, list, str, int, float, bool."""
    if is_message(value):
        return {
            name: to_plain(getattr(value, name), ftype=ft, truncate_length=truncate_length,
                           no_arr=no_arr, no_str=no_str)
            for name, ft in field_types(value).items()
        }
    if isinstance(value, bytes):
        text = "".join(chr(c) for c in value)
        if truncate_length is not None and len(value) > truncate_length:
            text = text[:truncate_length] + "..."
        return text
    if isinstance(value, str):
        if no_str:
            return f"<string length: <{len(value)}>>"
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + "..."
        return value
    if is_sequence(value):
        if no_arr and ftype is not None and ftype.kind != "scalar":
            return _abbreviation(value, ftype)
        items = list(value)
        truncated = truncate_length is not None and len(items) > truncate_length
        if truncated:
            items = items[:truncate_length]
        out = [to_plain(v, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
               for v in items]
        return out + ["..."] if truncated else out
    if hasattr(value, "item") and type(value) not in (bool, int, float):
        return value.item()  # numpy scalar
    return value


class _Dumper(yaml.SafeDumper):
    """Block style, insertion order, no line wrapping (as ``ros2 topic echo`` prints)."""


def to_yaml(value, *, truncate_length=DEFAULT_TRUNCATE_LENGTH, no_arr=False, no_str=False,
            flow_style=False):
    """YAML text of a message (or of a field picked out of one)."""
    data = to_plain(value, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, allow_unicode=True, width=sys.maxsize,
                     default_flow_style=flow_style)


def to_csv(value, *, truncate_length=DEFAULT_TRUNCATE_LENGTH, no_arr=False, no_str=False):
    """All leaf values of a message, depth first, separated by commas."""
    out = []

    def walk(v, ftype=None):
        if is_message(v):
            for name, ft in field_types(v).items():
                walk(getattr(v, name), ft)
        elif is_sequence(v):
            if no_arr and ftype is not None and ftype.kind != "scalar":
                out.append(_abbreviation(v, ftype))
                return
            for i, item in enumerate(v):
                if truncate_length is not None and i >= truncate_length:
                    out.append("...")
                    break
                walk(item)
        else:
            if isinstance(v, str) and no_str:
                v = f"<string length: <{len(v)}>>"
            elif isinstance(v, (str, bytes)) and truncate_length is not None \
                    and len(v) > truncate_length:
                v = v[:truncate_length] + ("..." if isinstance(v, str) else b"...")
            elif hasattr(v, "item") and type(v) not in (bool, int, float):
                v = v.item()
            out.append(str(v))

    walk(value)
    return ",".join(out)


# --------------------------------------------------------------------------------------------
# plain data (YAML) -> message
# --------------------------------------------------------------------------------------------
def _scalar(base, value, where):
    if base in _FLOAT_TYPES:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if base in _INT_TYPES or base in ("int", "uint"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"{where}: expected an integer, got {value!r}")
        return value
    if base == "boolean":
        if not isinstance(value, bool):
            raise TypeError(f"{where}: expected true/false, got {value!r}")
        return value
    if base in ("string", "wstring"):
        return value if isinstance(value, str) else str(value)
    if base == "byte":
        if isinstance(value, int):
            return bytes([value])
        if isinstance(value, str):
            return value.encode("latin-1")
        return bytes(value)
    if base == "char":
        return value if isinstance(value, str) else chr(value)
    return value


def fill_message(msg, values, *, stamp_setters=None, _where=""):
    """Set the fields of ``msg`` from a (YAML-loaded) dict, recursively.

    ``header: auto`` (a std_msgs/Header) and ``stamp: now`` (a builtin_interfaces/Time) register
    a setter in ``stamp_setters`` so that the caller can stamp each publication, as ros2cli does.
    Raises TypeError / AttributeError with a readable message on a mismatch.
    """
    if not isinstance(values, dict):
        raise TypeError(f"Value '{values}' is expected to be a dictionary but is a "
                        f"{type(values).__name__}")
    types = field_types(msg)
    for name, value in values.items():
        where = f"{_where}{name}"
        if name not in types:
            raise AttributeError(f"'{full_type_name(msg)}' has no field '{where}'")
        ft = types[name]
        if ft.kind == "scalar" and ft.is_message:
            cls = get_message_class(ft.base)
            if stamp_setters is not None and value == "auto" and ft.base == "std_msgs/Header":
                header = cls()
                setattr(msg, name, header)
                stamp_setters.append(lambda t, h=header: setattr(h, "stamp", t))
                continue
            if stamp_setters is not None and value == "now" and ft.base == "builtin_interfaces/Time":
                stamp_setters.append(lambda t, m=msg, n=name: setattr(m, n, t))
                continue
            sub = cls()
            fill_message(sub, value, stamp_setters=stamp_setters, _where=where + ".")
            setattr(msg, name, sub)
        elif ft.kind == "scalar":
            setattr(msg, name, _scalar(ft.base, value, where))
        else:
            if not isinstance(value, (list, tuple)):
                raise TypeError(f"{where}: expected a list, got {value!r}")
            if ft.is_message:
                cls = get_message_class(ft.base)
                items = []
                for i, v in enumerate(value):
                    sub = cls()
                    fill_message(sub, v, stamp_setters=stamp_setters, _where=f"{where}[{i}].")
                    items.append(sub)
            else:
                items = [_scalar(ft.base, v, f"{where}[{i}]") for i, v in enumerate(value)]
            setattr(msg, name, items)
    return msg
