"""What the ground-station scripts share: the step report the Rust tests
read, and MAVProxy driven non-interactively.

A script prints one JSON object per step ({"step", "ok", "detail"}) and
exits 1 at the first failed step (`report`). MAVProxy (`MavProxy`) reads
its commands from a pipe: a script writes them one at a time and waits
(bounded) for MAVProxy's own output.
"""

import contextlib
import json
import os
import queue
import re
import subprocess
import sys
import threading
import time


def report(step, ok, detail=None):
    print(json.dumps({"step": step, "ok": bool(ok), "detail": detail}, default=str), flush=True)
    if not ok:
        sys.exit(1)


class MavProxy:
    """MAVProxy on `udpout:addr`, in `workdir`, with only `modules` loaded;
    a wait for its output lasts `timeout_s` unless told otherwise."""

    def __init__(self, addr, workdir, modules, timeout_s=10.0):
        self.timeout_s = timeout_s
        mavproxy = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
        self.proc = subprocess.Popen(
            [sys.executable, mavproxy, f"--master=udpout:{addr}", "--source-system=255", "--nowait",
             "--default-modules=", f"--load-module={modules}"],
            cwd=workdir, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines = queue.Queue()
        # Every output line read so far.
        self.seen = []
        threading.Thread(target=lambda: [self.lines.put(l.rstrip("\n")) for l in self.proc.stdout],
                         daemon=True).start()

    def expect(self, pattern, timeout=None):
        """The first new output line matching `pattern`, or None."""
        deadline = time.time() + (self.timeout_s if timeout is None else timeout)
        while time.time() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.seen.append(line)
            m = re.search(pattern, line)
            if m:
                return m
        return None

    def send(self, cmd):
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()

    def exit(self):
        self.send("exit")
        self.proc.stdin.close()

    @contextlib.contextmanager
    def session(self):
        """Runs the steps: at a failed one, MAVProxy's last lines go to
        stderr; in any case MAVProxy does not outlive the script."""
        try:
            yield self
        except SystemExit:
            print("\n".join(self.seen[-30:]), file=sys.stderr)
            raise
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
