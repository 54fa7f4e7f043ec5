"""Checks the ctypes mirrors against the Rust contract that `somnav layout --json` prints:
every payload's type name, size, alignment, every field's name, offset, size and type, the
constants and the tags' values. Each difference is named (`Percept.winner: offset …`).

    somnav layout --json | python -m somnav_ipc.layout_check -
"""

import ctypes
import json
import sys

from . import payloads

_PRIMITIVES = {
    ctypes.c_uint8: "u8",
    ctypes.c_uint16: "u16",
    ctypes.c_uint32: "u32",
    ctypes.c_uint64: "u64",
    ctypes.c_float: "f32",
}


def describe(t) -> str:
    """A ctypes type as the Rust side describes a field's type: `u64`, `f32[3]`,
    `f32[3][512]` (innermost length first), a struct by its name."""
    if t in _PRIMITIVES:
        return _PRIMITIVES[t]
    if issubclass(t, ctypes.Array):
        return f"{describe(t._type_)}[{t._length_}]"
    if issubclass(t, ctypes.Structure):
        return t.__name__
    return t.__name__


def differences(contract: dict) -> list:
    """Every way the mirrors differ from `contract`, one line each (empty: they agree)."""
    out = []
    ours = {t.__name__: t for t in payloads.LAYOUTS}
    theirs = {l["name"]: l for l in contract["layouts"]}
    if contract["layout_version"] != payloads.LAYOUT_VERSION:
        out.append(
            f"LAYOUT_VERSION: {contract['layout_version']} in Rust, "
            f"{payloads.LAYOUT_VERSION} here"
        )
    for name in sorted(set(theirs) - set(ours)):
        out.append(f"{name}: a Rust payload with no mirror here")
    for name in sorted(set(ours) - set(theirs)):
        out.append(f"{name}: a mirror here of no Rust payload")
    for name in sorted(set(ours) & set(theirs)):
        t, l = ours[name], theirs[name]
        for what, rust, here in [
            ("type name", l["type_name"], t.type_name()),
            ("size", l["size"], ctypes.sizeof(t)),
            ("alignment", l["align"], ctypes.alignment(t)),
            ("topic", l["topic"], t.TOPIC),
            ("max_buffer", l["max_buffer"], t.MAX_BUFFER),
            ("max_publishers", l["max_publishers"], t.MAX_PUBLISHERS),
            ("history", l["history"], t.HISTORY),
        ]:
            if rust != here:
                out.append(f"{name}: {what} {rust!r} in Rust, {here!r} here")
        fields = [(f, getattr(t, f)) for f, _ in t._fields_]
        here_names = [f for f, _ in fields]
        rust_names = [f["name"] for f in l["fields"]]
        if here_names != rust_names:
            out.append(f"{name}: fields {rust_names} in Rust, {here_names} here")
        ctype = dict(t._fields_)
        for f in l["fields"]:
            fname = f["name"]
            if fname not in ctype:
                continue
            d = getattr(t, fname)
            for what, rust, here in [
                ("offset", f["offset"], d.offset),
                ("size", f["size"], d.size),
                ("type", f["type"], describe(ctype[fname])),
            ]:
                if rust != here:
                    out.append(f"{name}.{fname}: {what} {rust!r} in Rust, {here!r} here")
    for key, value in contract["constants"].items():
        here = getattr(payloads, key, None)
        if here != value:
            out.append(f"{key}: {value} in Rust, {here!r} here")
    for tag, values in contract["tags"].items():
        cls = payloads.TAGS.get(tag)
        if cls is None:
            out.append(f"{tag}: a Rust tag with no mirror here")
            continue
        for vname, value in values.items():
            here = getattr(cls, vname, None)
            if here != value:
                out.append(f"{tag}.{vname}: {value} in Rust, {here!r} here")
    for topic in contract["topics"]:
        if topic not in payloads.BY_TOPIC:
            out.append(f"topic '{topic}': no mirror here carries it")
    return out


def main(argv) -> int:
    if len(argv) != 2:
        print("usage: python -m somnav_ipc.layout_check FILE|-  (somnav layout --json)")
        return 2
    text = sys.stdin.read() if argv[1] == "-" else open(argv[1], encoding="utf-8").read()
    diffs = differences(json.loads(text))
    for d in diffs:
        print(f"layout drift: {d}")
    if diffs:
        print(
            "fix interfaces/python/somnav_ipc/payloads.py to match "
            "interfaces/node/src/payload/ (and LAYOUT_VERSION)"
        )
        return 1
    print(f"layouts agree: {len(payloads.LAYOUTS)} payloads, layout version {payloads.LAYOUT_VERSION}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
