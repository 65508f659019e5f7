"""Mohamed 2005's collocated hub PD as a Python client of ``flexlink serve`` (docs/protocol.md).

The law of ``scenarios/seed004_single_link_pd_chain.toml``'s ``hub_pd`` computed as
``flexlink/controllers/pid.py`` computes it, limited to the drive's command range from the
header (pid's ``output_limit``), so that a lockstep run reproduces ``flexlink run`` bit for bit:

    flexlink serve scenarios/seed004_single_link_pd_chain.toml --replace hub_pd \\
        --set controllers.hub_pd.output_limit=0.156
    python examples/remote/pd_client.py PORT [HOST]

``examples/remote/pd_client.c`` is the same client in C.
"""

import sys

from flexlink.remote import Client

KP, KI, KD = 2.0, 0.0, 0.06  # N m per rad, N m per rad s, N m s per rad (at the motor)
AMPLITUDE, T0 = 0.7853981633974483, 0.0  # the 45 deg step


def run(port: int, host: str = "127.0.0.1", timeout: float = 30.0) -> int:
    """Serve the PD to the server at host:port until the run ends; the commands sent."""
    with Client(host, port, timeout=timeout) as client:
        limit, dt, integral = client.ranges["drive"][1], 1.0 / client.rate, 0.0
        observation, done, sent = client.reset(), False, 0
        while not done:
            error = (AMPLITUDE if observation["time"] >= T0 else 0.0) - observation["hub_angle"]
            u = KP * error + KI * (integral + error * dt) - KD * observation["hub_rate"]
            if abs(u) < limit:
                integral += error * dt
            else:
                u = min(max(u, -limit), limit)
            observation, done = client.step({"drive": u})
            sent += 1
    return sent


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: pd_client.py PORT [HOST]")
    print(f"pd_client: {run(int(sys.argv[1]), *sys.argv[2:3])} commands sent")
