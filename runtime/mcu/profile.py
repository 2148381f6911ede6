"""Instructions per function from QEMU's trace of the check image.

Reads `qemu-system-arm -d in_asm,exec,nochain` output: each translated
block is logged once with its instructions under the function it starts
in ("IN: name"), and each execution as a "Trace" line naming the block's
address. Every execution counts the block's instructions to its function.
A bench script's helper (runtime/mcu/profile.sh), not a test.
"""
import collections
import re
import sys

TRACE = re.compile(r"Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/")


def main(log_path, top):
    blocks = {}  # block address -> (function, instructions)
    counts = collections.Counter()
    name, start, n = None, None, 0
    with open(log_path, errors="replace") as log:
        for line in log:
            if line.startswith("IN: "):
                name, start, n = line[4:].strip(), None, 0
            elif line.startswith("0x") and name is not None:
                if start is None:
                    start = int(line[2:10], 16)
                n += 1
            elif line.startswith("Trace"):
                if start is not None:
                    blocks[start] = (name, n)
                    name, start = None, None
                m = TRACE.match(line)
                if m:
                    fn, k = blocks.get(int(m.group(1), 16), ("(untranslated)", 0))
                    counts[fn] += k
    total = sum(counts.values())
    print(f"{total} instructions traced")
    for fn, c in counts.most_common(top):
        print(f"{c:12d} {100 * c / total:6.2f} %  {fn}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 30)
