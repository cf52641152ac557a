"""Benchmark: response times of ``stagelab app`` in headless Chromium (playwright).

Starts ``stagelab app --no-browser`` on a free 127.0.0.1 port and drives it as a
person would:

- LM stage: type a new FO and press Enter; the time from the keydown to the first
  animation frame in which the converged yaw cell of the numbers shows a new value;
- loop tuner, gains: type a new kp and press Enter; the time from the keydown to
  the first frame in which the Bode data of L (the ``ColumnDataSource`` named
  ``bode_L``) have changed in the browser;
- loop tuner, target: with the channel's design switched to ``targets``, type a
  new crossover ``fc [Hz]`` and press Enter; the time from the keydown to the
  first frame in which the Bode data of L changed (the channel tuned again for
  the new target, ``tune_channel``, then its Bode data).

Both times are read on the browser's clock (``performance.now()``). Per control:
``--warm`` changes first (kernels loaded, figures drawn once), then ``--n``
measured ones; median and max of the wall time, and of the CPU time the server
process used over the same window (user + system, ``/proc/PID/stat``). The load
average (``/proc/loadavg``) before and after each series is recorded beside it:
on a shared machine the wall times follow the load.

Without ``--wait-idle`` the changes follow each other 1.5 s apart, so that the
figure and the CM x CS map of one change are still being drawn when the next
comes (as when a person types); with it each change waits until the server has
been idle (its figure and map drawn).

Usage::

    pip install '.[app]' playwright    # and a Chromium: Debian's chromium package
    python benchmarks/bench_app.py [--n 7] [--warm 2] [--wait-idle] [--chromium /usr/bin/chromium] [--json PATH]

No timing assertions anywhere in the tests; the figures go to docs/app.md
(section ``## Response times``).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import time

from playwright.sync_api import sync_playwright

#: JavaScript: the element matching a selector, looked up through the shadow roots of the Bokeh widgets.
DEEP = """(sel) => {
  const deep = (root) => {
    const el = root.querySelector(sel);
    if (el) return el;
    for (const n of root.querySelectorAll('*')) {
      if (n.shadowRoot) { const r = deep(n.shadowRoot); if (r) return r; }
    }
    return null;
  };
  return deep(document);
}"""

#: JavaScript: remember the time of each Enter keydown.
KEY_CLOCK = """() => {
  window.__enter = null;
  document.addEventListener('keydown', (e) => { if (e.key === 'Enter') window.__enter = performance.now(); }, true);
}"""

#: JavaScript: a fingerprint of the Bode data of L in the browser.
BODE_PRINT = """() => {
  const mag = Bokeh.documents[0].get_model_by_name('bode_L').data.mag;
  return mag && mag.length ? `${mag.length}:${mag[Math.floor(mag.length / 3)]}:${mag[mag.length - 1]}` : '';
}"""

#: JavaScript: resolves with [ms since the Enter keydown, new value] on the first frame where ``probe()`` differs.
WAIT = """([old, sel]) => new Promise((resolve) => {
  const probe = sel === null ? (%s) : () => { const el = (%s)(sel); return el ? el.innerText.trim() : null; };
  const tick = () => {
    const now = probe();
    if (now !== null && now !== old && window.__enter !== null) resolve([performance.now() - window.__enter, now]);
    else requestAnimationFrame(tick);
  };
  tick();
})""" % (BODE_PRINT, DEEP)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cpu_s(pid: int) -> float:
    """User + system CPU time of process ``pid`` [s]."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def load_average() -> list[float]:
    return [float(x) for x in open("/proc/loadavg").read().split()[:3]]


def wait_idle(pid: int, quiet_s: float = 0.6, timeout_s: float = 120.0) -> None:
    """Wait until the server used under 0.02 s of CPU over ``quiet_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        before = cpu_s(pid)
        time.sleep(quiet_s)
        if cpu_s(pid) - before < 0.02:
            return


def series(page, pid: int, label: str, values, sel: str | None, args) -> dict:
    """Change the input labelled ``label`` to each of ``values``; times of the measured changes."""
    wall, cpu = [], []
    before = load_average()
    for i, value in enumerate(values):
        if args.wait_idle:
            wait_idle(pid)
        else:
            time.sleep(1.5)
        old = page.evaluate(BODE_PRINT) if sel is None else page.evaluate(f"(sel) => ({DEEP})(sel).innerText.trim()", sel)
        page.evaluate("() => { window.__enter = null; }")
        field = page.get_by_label(label, exact=True)
        field.fill(str(value))
        c0 = cpu_s(pid)
        field.press("Enter")
        ms, _ = page.evaluate(WAIT, [old, sel])
        c1 = cpu_s(pid)
        if i >= args.warm:
            wall.append(ms / 1e3)
            cpu.append(c1 - c0)
    return {"wall_s": {"median": statistics.median(wall), "max": max(wall)},
            "server_cpu_s": {"median": statistics.median(cpu), "max": max(cpu)},
            "n": len(wall), "load_before": before, "load_after": load_average(), "wait_idle": args.wait_idle}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=7, help="measured changes per control")
    ap.add_argument("--warm", type=int, default=2, help="warm-up changes per control")
    ap.add_argument("--wait-idle", action="store_true", help="each change once the server is idle")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    port = free_port()
    server = subprocess.Popen(["stagelab", "app", "--port", str(port), "--no-browser"], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    out: dict = {}
    try:
        for line in server.stdout:
            if "stagelab app at" in line:
                break
        else:
            raise SystemExit(f"stagelab app did not start (exit code {server.wait()})")
        base, count = f"http://127.0.0.1:{port}", args.warm + args.n
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=args.chromium, headless=True)
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.set_default_timeout(300_000)
            for route, ready, design, label, values, sel in (
                    ("lmstage", "yaw_urad", None, "FO", [round(0.60 + 0.02 * i, 2) for i in range(count)],
                     '[data-key="yaw_urad"]'),
                    ("loop", "pm_stiction_yaw", None, "kp", [50000 + 1000 * i for i in range(count)], None),
                    ("loop", "pm_stiction_yaw", "targets", "fc [Hz]", [70.0 + 2.0 * i for i in range(count)], None)):
                page.goto(f"{base}/{route}")
                page.locator(f'[data-key="{ready}"]').wait_for()
                if design is not None:  # the channel follows a target from here on
                    page.get_by_role("button", name=design, exact=True).click()
                wait_idle(server.pid)
                page.evaluate(KEY_CLOCK)
                out[label] = series(page, server.pid, label, values, sel, args)
                print(label, json.dumps(out[label]), flush=True)
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=30)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=2)
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
