#!/usr/bin/env python3
"""Summary of the `photo-frames` criterion group (benches/detect.rs) as a
Markdown table, standard library only.

Run from the crate root after

    cargo run --release --example evaluate -- --photos target/photos \\
        --photo-bench-frames target/photo-frames
    cargo bench --bench detect -- photo-frames

as `python3 scripts/photo-bench-summary.py [CRITERION_DIR]` (default
target/criterion). It reads each benchmark's `new/benchmark.json` (its id,
`NAME/found`, `NAME/not-found` or `NAME/track`) and `new/estimates.json`
(criterion's median of the per-iteration times, in ns) and prints, for detect on
found frames, on not-found frames, on all frames, and for track: the number of
frames, the median of the per-frame medians, the largest per-frame median and
the frames over the budget (3 ms for detect, 0.15 ms for a track window hit),
then lists the frames over the detect budget and the tracks over twice theirs.
"""
import json
import os
import statistics
import sys

# Issue targets: no frame's detect over 3 ms on one thread; a track window hit
# at median <= 0.15 ms.
DETECT_BUDGET_MS = 3.0
TRACK_BUDGET_MS = 0.15
GROUP = "photo-frames"


def load(root):
    """{kind: [(frame, median_ms)]} for kind in found, not-found, track."""
    group = os.path.join(root, GROUP)
    if not os.path.isdir(group):
        sys.exit("%s: not found (run `cargo bench --bench detect -- %s` first)" % (group, GROUP))
    out = {"found": [], "not-found": [], "track": []}
    # A frame benched as found in one run and not found in another (after a
    # change to the detector) leaves both folders behind: only the newer
    # estimate of a frame's detect counts.
    detect_at = {}
    for entry in sorted(os.listdir(group)):
        new = os.path.join(group, entry, "new")
        est = os.path.join(new, "estimates.json")
        if not os.path.isfile(est):
            continue  # criterion's own "report" folder, or an unfinished bench
        ident = entry
        meta = os.path.join(new, "benchmark.json")
        if os.path.isfile(meta):
            with open(meta) as f:
                ident = json.load(f).get("function_id") or entry
        # The id is NAME/KIND; criterion's folder name has the '/' as '_'.
        sep = "/" if "/" in ident else "_"
        frame, _, kind = ident.rpartition(sep)
        if kind not in out:
            continue
        with open(est) as f:
            median_ns = json.load(f)["median"]["point_estimate"]
        if kind == "track":
            out[kind].append((frame, median_ns / 1e6))
            continue
        when = os.path.getmtime(est)
        # Equal times (a copied folder) keep the first in name order.
        if frame not in detect_at or when > detect_at[frame][0]:
            detect_at[frame] = (when, kind, median_ns / 1e6)
    for frame, (_, kind, ms) in sorted(detect_at.items()):
        out[kind].append((frame, ms))
    return out


def row(label, items, budget_ms):
    if not items:
        return "| %s | 0 | | | |" % label
    ms = [t for _, t in items]
    worst = max(items, key=lambda x: x[1])
    over = sum(1 for t in ms if t > budget_ms)
    return "| %s | %d | %.3f | %.3f (%s) | %d |" % (
        label, len(ms), statistics.median(ms), worst[1], worst[0], over)


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join("target", "criterion")
    r = load(root)
    print("| measure | frames | median of per-frame medians, ms | largest per-frame median, ms (frame) | frames over budget |")
    print("|---|---|---|---|---|")
    print(row("`detect`, found", r["found"], DETECT_BUDGET_MS))
    print(row("`detect`, not found", r["not-found"], DETECT_BUDGET_MS))
    print(row("`detect`, all frames", r["found"] + r["not-found"], DETECT_BUDGET_MS))
    print(row("`track` after a found frame", r["track"], TRACK_BUDGET_MS))
    print()
    print("Budgets: %.1f ms a frame for `detect`, %.2f ms for `track`." % (DETECT_BUDGET_MS, TRACK_BUDGET_MS))
    over = [("detect, found", f, t) for f, t in r["found"] if t > DETECT_BUDGET_MS]
    over += [("detect, not found", f, t) for f, t in r["not-found"] if t > DETECT_BUDGET_MS]
    over += [("track", f, t) for f, t in r["track"] if t > 2 * TRACK_BUDGET_MS]
    if over:
        print()
        print("Over the detect budget, or a track over twice its budget:")
        print()
        for kind, f, t in sorted(over, key=lambda x: -x[2]):
            print("- %s %s: %.3f ms" % (f, kind, t))


main()
