#!/usr/bin/env bash
# Fails when a dependency declares a newer `rust-version` than colormark's own.
#
# Reads `cargo metadata` with every feature on and follows the normal and build
# dependencies from colormark (what a user's build compiles); dev-dependencies
# (tests, benches, examples) are listed when newer but do not fail the check,
# since they do not limit which compilers can build the library.
# Needs python3 for the JSON.
#
# Usage: scripts/check-msrv.sh
set -euo pipefail
cd "$(dirname "$0")/.."

cargo metadata --format-version 1 --all-features --locked | python3 -c '
import json, sys

def key(v):
    """1.89 / 1.89.0 -> (1, 89, 0) so that versions compare numerically."""
    parts = [int(p) for p in v.split(".")]
    return tuple(parts + [0] * (3 - len(parts)))

meta = json.load(sys.stdin)
pkgs = {p["id"]: p for p in meta["packages"]}
nodes = {n["id"]: n for n in meta["resolve"]["nodes"]}
root = meta["resolve"]["root"]
own = pkgs[root]["rust_version"]
if not own:
    sys.exit("error: Cargo.toml declares no rust-version")

def reach(kinds_ok):
    seen, todo = set(), [root]
    while todo:
        for d in nodes[todo.pop()]["deps"]:
            kinds = {k["kind"] for k in d["dep_kinds"]}
            if kinds & kinds_ok and d["pkg"] not in seen:
                seen.add(d["pkg"])
                todo.append(d["pkg"])
    return seen

built = reach({None, "build"})
newer = lambda ids: sorted(
    (pkgs[i]["name"], pkgs[i]["version"], pkgs[i]["rust_version"])
    for i in ids
    if pkgs[i]["rust_version"] and key(pkgs[i]["rust_version"]) > key(own)
)
# Dev-dependencies of the root only: their own dependencies are reached through them.
dev = set()
for d in nodes[root]["deps"]:
    if any(k["kind"] == "dev" for k in d["dep_kinds"]):
        dev.add(d["pkg"])
dev_all = set(dev)
todo = list(dev)
while todo:
    for d in nodes[todo.pop()]["deps"]:
        if d["pkg"] not in dev_all and any(k["kind"] != "dev" for k in d["dep_kinds"]):
            dev_all.add(d["pkg"])
            todo.append(d["pkg"])
dev_only = dev_all - built

highest = max((pkgs[i]["rust_version"] for i in built if pkgs[i]["rust_version"]), key=key, default=None)
print(f"colormark rust-version {own}; highest among its {len(built)} dependencies: {highest}")
for name, version, rv in newer(dev_only):
    print(f"note: dev-dependency {name} {version} needs {rv} (tests only)")
bad = newer(built)
for name, version, rv in bad:
    print(f"error: {name} {version} declares rust-version {rv} > {own}")
sys.exit(1 if bad else 0)
'
