"""Message classes of Google's protobuf runtime from the .proto files beside this module.

A reader for the small proto2 subset these files use (top-level ``enum`` and ``message``
blocks; fields ``label type name = N [packed=true];``), building a FileDescriptorProto, so
that no protoc is needed.  The schema files are the test's independent statement of the wire
format, written from the protocol facts.
"""
from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

HERE = Path(__file__).resolve().parent
SCHEMAS = {"1": "fri_1.proto", "2.5": "fri_2_5.proto", "2.7": "fri_2_7.proto"}

_SCALARS = {
    "double": descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
    "uint32": descriptor_pb2.FieldDescriptorProto.TYPE_UINT32,
    "int32": descriptor_pb2.FieldDescriptorProto.TYPE_INT32,
    "uint64": descriptor_pb2.FieldDescriptorProto.TYPE_UINT64,
    "string": descriptor_pb2.FieldDescriptorProto.TYPE_STRING,
}
_LABELS = {
    "required": descriptor_pb2.FieldDescriptorProto.LABEL_REQUIRED,
    "optional": descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL,
    "repeated": descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED,
}


def _strip_comments(text: str) -> str:
    return re.sub(r"//[^\n]*", "", text)


def parse(path: Path) -> descriptor_pb2.FileDescriptorProto:
    text = _strip_comments(path.read_text())
    fd = descriptor_pb2.FileDescriptorProto(name=path.name, syntax="proto2")
    fd.package = re.search(r"package\s+(\w+)\s*;", text).group(1)
    enums = set()
    for name, body in re.findall(r"enum\s+(\w+)\s*\{([^}]*)\}", text):
        e = fd.enum_type.add(name=name)
        enums.add(name)
        for vname, num in re.findall(r"(\w+)\s*=\s*(-?\d+)\s*;", body):
            e.value.add(name=vname, number=int(num))
    for name, body in re.findall(r"message\s+(\w+)\s*\{([^}]*)\}", text):
        m = fd.message_type.add(name=name)
        for label, typ, fname, num, opts in re.findall(
                r"(required|optional|repeated)\s+(\w+)\s+(\w+)\s*=\s*(\d+)\s*(\[[^\]]*\])?\s*;", body):
            f = m.field.add(name=fname, number=int(num), label=_LABELS[label])
            if typ in _SCALARS:
                f.type = _SCALARS[typ]
            elif typ in enums:
                f.type = descriptor_pb2.FieldDescriptorProto.TYPE_ENUM
                f.type_name = f".{fd.package}.{typ}"
            else:
                f.type = descriptor_pb2.FieldDescriptorProto.TYPE_MESSAGE
                f.type_name = f".{fd.package}.{typ}"
            if opts and "packed=true" in opts.replace(" ", ""):
                f.options.packed = True
    return fd


@lru_cache(maxsize=None)
def classes(version: str) -> dict:
    """{message name: class} of one schema ('1', '2.5' or '2.7')."""
    fd = parse(HERE / SCHEMAS[version])
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fd)
    fdesc = pool.FindFileByName(fd.name)
    return {name: message_factory.GetMessageClass(d) for name, d in fdesc.message_types_by_name.items()}
