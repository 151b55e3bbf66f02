"""The simulated ROS stack's achieved real-time factor and CPU per node, against a baseline, in one run.

    ./run python bench/bench_stack.py [--baseline REF] [--modes sensor_based sensorless] [--parts 2] [--rtf 3]
                                      [--repeats 1] [--profile] [--out bench/results/stack.json]

For each variant (``current``: this working tree; ``baseline``: the commit REF, checked out with
``git worktree add`` into a temporary folder and run with the same environment, its own sources first on
PYTHONPATH: its nodes, configs and feed job) and each mode, the main job ``onejoc-feed --parts N`` runs
with the same seed; the variants alternate (baseline, current, baseline, ...) so that the machine's load
hits both alike. While it runs, every process of the job (the feed client, the stack runner and each node)
is sampled from /proc (user + system CPU seconds). Reported per run: parts fed, simulated and wall time of
the feeds and the achieved real-time factor (the job's own ``achieved_real_time_factor``: simulated s / wall
s over the feeds), and per node the CPU seconds per simulated second (a core's share at x1; multiply by the
achieved factor for the share of a core). On a shared machine compare the CPU per simulated second and the
ratios of one run, not wall times across runs.

``--profile``: also run every node of the current variant under cProfile (``ONEJOC_PROFILE_DIR``, see
onejoc_ros/nodes/parameters.py) and print the top functions per node.

The interfaces (onejoc_interfaces) are this tree's build: the baseline must have the same .msg/.action files
(checked; otherwise set it up in its own clone).
"""
from __future__ import annotations

import argparse
import json
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLK_TCK = os.sysconf("SC_CLK_TCK")
NODES = ("sim_bridge", "fence_driver_node", "vision_node", "planner_node", "executor_node")


def _proc_children() -> dict[int, list[int]]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        ppid = int(stat[stat.rindex(")") + 2:].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    return children


def _cpu_and_name(pid: int) -> tuple[float, str] | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read()
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read().split(b"\0")
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()
    cpu = (int(fields[11]) + int(fields[12])) / CLK_TCK      # utime + stime of the process (all its threads)
    args = [a.decode(errors="replace") for a in cmd if a]
    if not args:
        return cpu, "?"
    name = ""
    for a in args:
        if a.startswith("__node:="):
            name = a.split("=", 1)[1]
    if not name:
        name = "onejoc-feed" if any("onejoc-feed" in a or "stack.feed" in a for a in args) else Path(args[0]).name \
            if args else "?"
    return cpu, name


class CpuSampler:
    """CPU seconds of a process tree, by node name (the last reading of each process before it exits)."""

    def __init__(self, root_pid: int, period: float = 0.5) -> None:
        self.root = root_pid
        self.period = period
        self.cpu: dict[int, tuple[float, str]] = {}
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _sample(self) -> None:
        tree = _proc_children()
        todo, seen = [self.root], set()
        while todo:
            pid = todo.pop()
            if pid in seen:
                continue
            seen.add(pid)
            got = _cpu_and_name(pid)
            if got is not None:
                cpu, name = got
                known = self.cpu.get(pid)
                if known is not None and (not name or name == "?"):
                    name = known[1]         # exiting (a zombie has no command line): keep the name
                if known is None or cpu >= known[0]:
                    self.cpu[pid] = (cpu, name)
            todo += tree.get(pid, [])

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            self._sample()

    def stop(self) -> dict[str, float]:
        self._stop.set()
        self.thread.join()
        by_name: dict[str, float] = {}
        for cpu, name in self.cpu.values():
            by_name[name] = by_name.get(name, 0.0) + cpu
        return by_name


def _env_for(variant_root: Path | None, profile_dir: Path | None) -> dict[str, str]:
    env = dict(os.environ)
    if variant_root is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(variant_root)] + [p for p in env.get("PYTHONPATH", "").split(
            os.pathsep) if p])
    if profile_dir is not None:
        env["ONEJOC_PROFILE_DIR"] = str(profile_dir)
    env.pop("ROS_DOMAIN_ID", None)          # the job takes a free one (domain_coordinator)
    return env


def run_feed(variant: str, root: Path | None, mode: str, parts: int, rtf: float, seed: int,
             profile_dir: Path | None = None) -> dict:
    out = Path(tempfile.mkdtemp(prefix=f"bench-stack-{variant}-{mode}-"))
    code = "import sys; from onejoc_ros.stack.feed import main; sys.exit(main())"
    cmd = [sys.executable, "-c", code, "--mode", mode, "--parts", str(parts), "--seed", str(seed),
           "--rtf", str(rtf), "--out", str(out)]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, env=_env_for(root, profile_dir), cwd=str(root or ROOT),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sampler = CpuSampler(proc.pid)
    output, _ = proc.communicate()
    cpu = sampler.stop()
    wall = time.monotonic() - t0
    row: dict = {"variant": variant, "mode": mode, "parts": parts, "rtf_requested": rtf, "exit": proc.returncode,
                 "job_wall": wall, "cpu": cpu}
    summary_path = out / "summary.json"
    if summary_path.is_file():
        s = json.loads(summary_path.read_text())["summary"]
        row.update(fed=s.get("succeeded"), sim_time=s.get("sim_time"), wall_time=s.get("wall_time"),
                   rtf=s.get("achieved_real_time_factor"), startup=s.get("startup_wall_time"),
                   radius_error_max=s.get("radius_error_max"), replans=s.get("replans"),
                   errors=s.get("errors"))
    else:
        row["error"] = output[-2000:]
    row["output_tail"] = output[-600:]
    shutil.rmtree(out, ignore_errors=True)
    return row


def _print_table(rows: list[dict]) -> None:
    names = ["onejoc-feed"] + list(NODES)
    head = f"{'variant':<9} {'mode':<13} {'fed':>5} {'sim s':>7} {'wall s':>7} {'RTF':>6} | " + " ".join(
        f"{n.replace('_node', '')[:11]:>11}" for n in names) + f" {'total':>7}"
    print("CPU s per simulated s (x RTF = share of a core):")
    print(head)
    print("-" * len(head))
    for r in rows:
        sim = r.get("sim_time") or float("nan")
        cells = " ".join(f"{r['cpu'].get(n, 0.0) / sim:11.3f}" for n in names)
        total = sum(v for k, v in r["cpu"].items() if k in names) / sim
        print(f"{r['variant']:<9} {r['mode']:<13} {str(r.get('fed', '?')) + '/' + str(r['parts']):>5} "
              f"{sim:7.1f} {r.get('wall_time') or float('nan'):7.1f} {r.get('rtf') or float('nan'):6.2f} | "
              f"{cells} {total:7.3f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default="ea27d85", help="git ref of the baseline (default: ea27d85, before "
                    "issue 13's stack work); 'none': no baseline")
    ap.add_argument("--modes", nargs="+", default=["sensor_based", "sensorless"])
    ap.add_argument("--parts", type=int, default=2)
    ap.add_argument("--rtf", type=float, default=3.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--profile", action="store_true", help="cProfile every node of the current variant")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "stack.json"))
    args = ap.parse_args(argv)

    variants: list[tuple[str, Path | None]] = []
    tmp = None
    if args.baseline != "none":
        diff = subprocess.run(["git", "diff", "--quiet", args.baseline, "--", "onejoc_interfaces"], cwd=ROOT)
        if diff.returncode != 0:
            print(f"bench_stack: the interfaces differ between {args.baseline} and this tree: set the baseline up "
                  "in its own clone", file=sys.stderr)
            return 2
        tmp = Path(tempfile.mkdtemp(prefix="bench-stack-baseline-"))
        subprocess.run(["git", "worktree", "add", "--detach", str(tmp / "tree"), args.baseline], cwd=ROOT,
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        variants.append(("baseline", tmp / "tree"))
    variants.append(("current", None))
    profile_dir = Path(tempfile.mkdtemp(prefix="bench-stack-profile-")) if args.profile else None
    rows = []
    try:
        for _ in range(args.repeats):
            for mode in args.modes:
                for name, root in variants:
                    prof = profile_dir / mode if (profile_dir and name == "current") else None
                    row = run_feed(name, root, mode, args.parts, args.rtf, args.seed, prof)
                    rows.append(row)
                    print(f"  {name} {mode}: fed {row.get('fed')}/{args.parts}, RTF {row.get('rtf')}, "
                          f"job {row['job_wall']:.0f} s", flush=True)
    finally:
        if tmp is not None:
            subprocess.run(["git", "worktree", "remove", "--force", str(tmp / "tree")], cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            shutil.rmtree(tmp, ignore_errors=True)
    print()
    _print_table(rows)
    for mode in args.modes:
        base = [r for r in rows if r["variant"] == "baseline" and r["mode"] == mode and r.get("rtf")]
        cur = [r for r in rows if r["variant"] == "current" and r["mode"] == mode and r.get("rtf")]
        if base and cur:
            b = sum(r["rtf"] for r in base) / len(base)
            c = sum(r["rtf"] for r in cur) / len(cur)
            cpu_b = sum(sum(r["cpu"].values()) / r["sim_time"] for r in base) / len(base)
            cpu_c = sum(sum(r["cpu"].values()) / r["sim_time"] for r in cur) / len(cur)
            print(f"{mode}: achieved RTF x{c:.2f} vs x{b:.2f} ({c / b:.2f} times); CPU per simulated s "
                  f"{cpu_c:.3f} vs {cpu_b:.3f} ({cpu_b / cpu_c:.2f} times less)")
    if profile_dir is not None:
        for mode in args.modes:
            for f in sorted((profile_dir / mode).glob("*.prof")):
                print(f"\n-- profile {mode} {f.stem}")
                pstats.Stats(str(f)).sort_stats("tottime").print_stats(12)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"time": time.strftime("%Y-%m-%d %H:%M:%S"), "args": vars(args), "rows": rows},
                              indent=2))
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
