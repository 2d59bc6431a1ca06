#!/usr/bin/env python3
"""Validate every message of a pkmctl MCAP log against the JSON schema of the schema it names.

usage: validate_foxglove.py FILE SCHEMA_DIR

- A `foxglove.*` protobuf channel (the Foxglove SDK's types): the message is decoded with the
  descriptor set the log carries as its schema (python `protobuf`), put in the JSON form of
  Foxglove's JSON schemas (time and duration as {sec, nsec}, enums as integers, bytes as
  base64, every field present), and validated against SCHEMA_DIR/<Name>.json, the published
  Foxglove JSON schema (python `jsonschema`).
- A `jsonschema` channel (pkmctl's own): the JSON message against the log's own schema.

Prints one JSON object: {"validated": {schema: n}, "errors": [first few], "unknown": [...]}.
"""

import base64
import json
import os
import sys

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import FieldDescriptor
from jsonschema import Draft7Validator
from mcap.reader import make_reader

TIME_TYPES = ("google.protobuf.Timestamp", "google.protobuf.Duration")


def to_json(msg):
    out = {}
    for f in msg.DESCRIPTOR.fields:
        value = getattr(msg, f.name)
        repeated = f.label == FieldDescriptor.LABEL_REPEATED
        items = list(value) if repeated else [value]
        conv = [field_json(f, v) for v in items]
        out[f.name] = conv if repeated else conv[0]
    return out


def field_json(f, v):
    if f.type == FieldDescriptor.TYPE_MESSAGE:
        if f.message_type.full_name in TIME_TYPES:
            return {"sec": v.seconds, "nsec": v.nanos}
        return to_json(v)
    if f.type == FieldDescriptor.TYPE_BYTES:
        return base64.b64encode(v).decode()
    return v  # enums are ints already


def main():
    path, schema_dir = sys.argv[1], sys.argv[2]
    classes, validators = {}, {}
    out = {"validated": {}, "errors": [], "unknown": []}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            key = (schema.id, schema.name)
            if schema.encoding == "protobuf":
                if key not in classes:
                    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
                    pool = descriptor_pool.DescriptorPool()
                    for fd in fds.file:
                        pool.Add(fd)
                    desc = pool.FindMessageTypeByName(schema.name)
                    classes[key] = message_factory.GetMessageClass(desc)
                    file = os.path.join(schema_dir, schema.name.split(".", 1)[1] + ".json")
                    if not os.path.exists(file):
                        out["unknown"].append(schema.name)
                        validators[key] = None
                    else:
                        with open(file) as s:
                            validators[key] = Draft7Validator(json.load(s))
                body = to_json(classes[key].FromString(message.data))
            elif schema.encoding == "jsonschema":
                if key not in validators:
                    validators[key] = Draft7Validator(json.loads(schema.data))
                body = json.loads(message.data)
            else:
                out["unknown"].append(schema.encoding)
                continue
            v = validators[key]
            if v is None:
                continue
            errors = list(v.iter_errors(body))
            if errors and len(out["errors"]) < 5:
                e = errors[0]
                out["errors"].append(
                    "%s %s: %s at %s" % (channel.topic, schema.name, e.message, list(e.path))
                )
            if not errors:
                out["validated"][schema.name] = out["validated"].get(schema.name, 0) + 1
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
