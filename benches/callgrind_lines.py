#!/usr/bin/env python3
"""Instructions per tick by source line, through the inline chain.

callgrind's own annotation gives the cost of inlined code to the file it
was inlined from (`zip.rs`, `range.rs`, ...), which hides which line of the
crate spent it. This script gives each instruction's cost to the innermost
frame of its inline chain (`addr2line -i`) that lies under `--under`
(default: this crate's `src/`), optionally skipping frames in files named
by `--skip` (e.g. `kernels.rs`, to charge a kernel's cost to its caller).

    HQP_CALLGRIND_CASE=humanoid_g1 HQP_TICKS=500 valgrind --tool=callgrind \\
        --dump-instr=yes --callgrind-out-file=cg.out \\
        --toggle-collect='*case_with_stats*closure*' target/release/deps/whole_body-<hash>
    benches/callgrind_lines.py cg.out target/release/deps/whole_body-<hash> --ticks 500
    benches/callgrind_lines.py cg.out <binary> --ticks 500 --skip kernels.rs --by-file

Needs line tables in the binary (`[profile.bench.package.hqp]` has them)
and binutils' `addr2line`.
"""
import argparse
import collections
import os
import re
import subprocess


def self_costs(path, binary):
    """Self cost per instruction address of `binary`'s object."""
    costs = collections.Counter()
    names, obj, last, skip = {}, None, 0, False
    base = os.path.basename(binary)
    for line in open(path):
        line = line.rstrip("\n")
        m = re.match(r"c?ob=\((\d+)\)(?: (.*))?", line)
        if m:
            if m.group(2):
                names[m.group(1)] = m.group(2)
            if line.startswith("ob="):
                obj = names.get(m.group(1), "")
            continue
        if line.startswith("calls="):
            skip = True  # the next line is the call's inclusive cost
            continue
        if not line or line[0] not in "0123456789+-*":
            continue
        parts = line.split()
        a = parts[0]
        if a.startswith("0x"):
            addr = int(a, 16)
        elif a[0] == "+":
            addr = last + int(a[1:])
        elif a[0] == "-":
            addr = last - int(a[1:])
        elif a == "*":
            addr = last
        else:
            continue
        last = addr
        if skip:
            skip = False
            continue
        if obj and os.path.basename(obj) == base and len(parts) >= 3:
            costs[addr] += int(parts[2])
    return costs


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", help="callgrind output written with --dump-instr=yes")
    p.add_argument("binary", help="the profiled binary")
    p.add_argument("--ticks", type=float, default=1.0, help="divide by this many ticks")
    p.add_argument("--under", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))
    p.add_argument("--skip", action="append", default=[], help="file name whose frames are skipped")
    p.add_argument("--top", type=int, default=40)
    p.add_argument("--by-file", action="store_true", help="sum by file instead of by line")
    args = p.parse_args()
    under = os.path.realpath(args.under)
    costs = self_costs(args.out, args.binary)
    addrs = sorted(costs)
    chains, cur = {}, None
    for i in range(0, len(addrs), 4096):
        batch = addrs[i : i + 4096]
        out = subprocess.run(
            ["addr2line", "-i", "-a", "-e", args.binary] + [hex(a) for a in batch],
            capture_output=True, text=True, check=True,
        ).stdout
        for l in out.splitlines():
            if l.startswith("0x"):
                cur = int(l, 16)
                chains[cur] = []
            else:
                chains[cur].append(l.split(" ")[0])
    totals = collections.Counter()
    for a in addrs:
        key = "(outside)"
        for frame in chains.get(a, []):
            file = frame.rsplit(":", 1)[0]
            if os.path.realpath(file).startswith(under) and os.path.basename(file) not in args.skip:
                key = os.path.relpath(os.path.realpath(file), os.path.dirname(under))
                if not args.by_file:
                    key += ":" + frame.rsplit(":", 1)[1]
                break
        totals[key] += costs[a]
    print(f"total {sum(totals.values()) / args.ticks:.0f} instructions per tick")
    for key, v in totals.most_common(args.top):
        print(f"{v / args.ticks:10.0f}  {key}")


if __name__ == "__main__":
    main()
