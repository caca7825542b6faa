"""Benchmark: the agent node's memory over a long run, against the env node.

Starts the env node (``rl-env``) on ``--env`` and the agent node (``rl-agent``) with the
car demo's agent (texplore: M5 trees, a history of 2 actions, parallel UCT, the car grid),
each in its own process, on a domain id of their own. The env node answers at once, so
the agent paces the run: each action 1 / ``--actrate`` s after its state (the demo's
``immediate`` answers would run the pair as fast as it can). It samples the agent
process's resident memory (VmRSS) every ``--interval`` seconds for ``--minutes``. The
agent's options take ``--max-experiences`` (default: the agent node's own default cap)
and any ``--agent-param NAME:=VALUE``.

Prints one line per sample (minutes, RSS, actions taken so far from the agent's episode
lines) and at the end: RSS at start and end, the least-squares slope in MB per minute over
the whole run and over its last half, and the actions (experiences) taken. Asserts
nothing. Run in the workspace environment::

    python tests/bench/soak.py --minutes 60
"""

from __future__ import annotations

import argparse
import re
import time

import numpy as np

from rl_common.testing import NodeProcess, executable, isolate_ros

#: The agent node's episode line: number, reward, actions.
EPISODE = re.compile(r"Episode \d+ reward: -?[\d.]+ \((\d+) actions\)")
#: The car demo's agent (car_interface/launch/car_demo.launch.py) but ``immediate``.
CAR_AGENT = {"agent": "texplore", "model": "m5tree", "history": "2", "planner": "paralleluct",
             "bins": "12,120,4,10"}


def rss_mb(pid: int) -> float:
    """Return the resident memory of process ``pid`` in MB (VmRSS)."""
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for process {pid}")


def slope(minutes: np.ndarray, mb: np.ndarray) -> float:
    """Return the least-squares slope of ``mb`` over ``minutes`` (MB per minute)."""
    return float(np.polyfit(minutes, mb, 1)[0]) if minutes.size > 1 else float("nan")


def ros_args(params: dict[str, str]) -> list[str]:
    """Return ``--ros-args -p k:=v ...`` for ``params``."""
    out = ["--ros-args"]
    for key, value in params.items():
        out += ["-p", f"{key}:={value}"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="length of the run")
    parser.add_argument("--interval", type=float, default=30.0, help="seconds between samples")
    parser.add_argument("--env", default="car2to5", help="the env node's domain")
    parser.add_argument("--actrate", type=float, default=10.0, help="actions per second")
    parser.add_argument("--max-experiences", type=int, default=None,
                        help="the agent's cap (default: the agent node's default)")
    parser.add_argument("--agent-param", action="append", default=[], metavar="NAME:=VALUE",
                        help="another agent node parameter (repeatable)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the env and the agent")
    args = parser.parse_args()
    if args.minutes <= 0 or args.interval <= 0:
        parser.error("--minutes and --interval must be > 0")
    agent = {**CAR_AGENT, "actrate": str(args.actrate), "seed": str(args.seed)}
    if args.max_experiences is not None:
        agent["max_experiences"] = str(args.max_experiences)
    for item in args.agent_param:
        name, sep, value = item.partition(":=")
        if not sep:
            parser.error(f"--agent-param takes NAME:=VALUE, got {item!r}")
        agent[name] = value
    domain = isolate_ros()
    print(f"# domain id {domain}; env {args.env}; agent {agent}")
    env_cmd = [executable("rl_env", "env"), *ros_args({"env": args.env, "seed": str(args.seed)})]
    agent_cmd = [executable("rl_agent", "agent"), *ros_args(agent)]
    with NodeProcess(env_cmd) as env, NodeProcess(agent_cmd) as node:
        node.wait_for(r"Episode 1 reward", timeout=600)
        start = time.monotonic()
        print(f"{'minute':>7} {'RSS MB':>8} {'actions':>8}")
        samples: list[tuple[float, float]] = []
        while True:
            minute = (time.monotonic() - start) / 60
            if node.proc.poll() is not None or env.proc.poll() is not None:
                print("# a node ended early:\n" + node.output[-2000:] + env.output[-2000:])
                break
            mb = rss_mb(node.proc.pid)
            actions = sum(int(n) for n in EPISODE.findall(node.output))
            samples.append((minute, mb))
            print(f"{minute:7.1f} {mb:8.1f} {actions:8d}", flush=True)
            if minute >= args.minutes:
                break
            time.sleep(args.interval)
        capped = "learnt from max_experiences" in node.output
    t, mb = (np.array(c) for c in zip(*samples, strict=True))
    late = t >= t[-1] / 2
    print(f"RSS {mb[0]:.1f} -> {mb[-1]:.1f} MB over {t[-1]:.1f} min; slope "
          f"{slope(t, mb):.3f} MB/min (whole), {slope(t[late], mb[late]):.3f} MB/min (last half);"
          f" {actions} actions; cap reached: {capped}")


if __name__ == "__main__":
    main()
