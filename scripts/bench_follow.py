"""Benchmark: ``ddh-twin follow`` against a 1 kHz live stream (twin/rig/stream.py, issue 34).

Synthesises a log with the twin (the loaded simple sine's plant in full fidelity, open loop, a
1 kHz sample rate with the rig-log noise), streams it over loopback UDP at real time and follows
it; prints the lags from each sample's arrival to the twin's estimate (median, 95 %, max), the
follower's wall time over the stream's, and the dropped datagrams.

    .venv/bin/python scripts/bench_follow.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import socket
import threading

import numpy as np

from twin import scenario
from twin.rig import log as rig_log
from twin.rig import stream


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    scn = scenario.load("simple-sine", ["fidelity=full", "load.kind=constant",
                                        "load.force_N=5000", f"duration_s={args.seconds + 1}"])
    t = np.arange(0.0, args.seconds, 1e-3)
    lg = rig_log.synthesize(scn, t, 3.0 * np.sin(2 * np.pi * 0.5 * t),
                            noise={"x": 1e-6, "p_a": 2e4, "p_b": 2e4})
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        url = f"udp://127.0.0.1:{s.getsockname()[1]}"
    ready, out = threading.Event(), []
    th = threading.Thread(target=lambda: out.append(stream.follow(url, scn, 5.0, ready.set)))
    th.start()
    ready.wait(60.0)
    sent = stream.stream(lg, url, speed=1.0)
    th.join()
    print(f"streamed {sent['samples']:.0f} samples at 1 kHz in {sent['wall_s']:.3f} s "
          f"(the sender at most {1e3 * sent['max_late_s']:.3g} ms late)")
    print(out[0].report())


if __name__ == "__main__":
    main()
