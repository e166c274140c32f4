"""Fast DDS over a real network: a UDP-only participant profile, and the ports a domain uses.

Shared memory: rmw_fastrtps leaves Fast DDS's builtin transports (shared memory *and* UDPv4) on
with ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, and Fast DDS picks shared memory between two
participants it takes to be on one machine. Hosts that are network namespaces of one machine
share /dev/shm, so their traffic could bypass the network (and any loss put on it). The profile
of ``udp_only_profile`` is uavtrack's default profile (``domains.FASTDDS_PROFILE``: the discovery
and heartbeat timing) with the builtin transports off and one UDPv4 transport instead. (With
``LOCALHOST`` rmw_fastrtps adds shared memory back on top of any profile: do not use it across hosts.)

Ports (RTPS 2.x well-known ports, Fast DDS defaults PB = 7400, DG = 250, PG = 2, d0 = 0, d1 = 10,
d2 = 1, d3 = 11), for domain d and participant id p (0, 1, ... in the order participants start on
one host): discovery multicast 7400 + 250 d, user multicast 7401 + 250 d, discovery unicast
7410 + 250 d + 2 p, user unicast 7411 + 250 d + 2 p; all UDP.
"""

from __future__ import annotations

from pathlib import Path

from uavtrack_tools.ros.domains import FASTDDS_PROFILE

PB, DG, PG, D0, D1, D2, D3 = 7400, 250, 2, 0, 10, 1, 11

_TRANSPORTS = """
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>uavtrack_udpv4</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>{peers_range}</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>"""
_USE = """
      <userTransports><transport_id>uavtrack_udpv4</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>"""


def udp_only_profile(path: Path, peers_range: int = 4) -> Path:
    """Write uavtrack's profile with UDPv4 as the only transport to ``path``. ``peers_range``: how
    many participant ids per static peer address are probed (participants on one host)."""
    text = FASTDDS_PROFILE.read_text()
    profiles_open = text.index(">", text.index("<profiles")) + 1
    rtps_open = text.index("<rtps>") + len("<rtps>")
    if not profiles_open < rtps_open:
        raise ValueError(f"{FASTDDS_PROFILE}: expected <rtps> inside <profiles>")
    text = (text[:profiles_open] + _TRANSPORTS.format(peers_range=int(peers_range))
            + text[profiles_open:rtps_open] + _USE + text[rtps_open:])
    path.write_text(text)
    return path


def dds_ports(domain_id: int, participants: int = 1) -> dict:
    """The UDP ports domain ``domain_id`` uses on a host that runs ``participants`` participants."""
    base = PB + DG * domain_id
    return {"discovery_multicast": base + D0, "user_multicast": base + D2,
            "discovery_unicast": [base + D1 + PG * p for p in range(participants)],
            "user_unicast": [base + D3 + PG * p for p in range(participants)]}


def all_ports(domain_id: int, participants: int = 1) -> list[int]:
    ports = dds_ports(domain_id, participants)
    return sorted({ports["discovery_multicast"], ports["user_multicast"],
                   *ports["discovery_unicast"], *ports["user_unicast"]})


def main(argv=None) -> int:
    """``python -m uavtrack_tools.ddsnet DOMAIN [--participants N] [--write-profile PATH]``."""
    import argparse
    import json

    p = argparse.ArgumentParser(prog="python -m uavtrack_tools.ddsnet",
                                description="Print the UDP ports a ROS 2 domain uses with Fast DDS on one host "
                                            "(JSON); optionally write uavtrack's UDP-only Fast DDS profile.")
    p.add_argument("domain_id", type=int)
    p.add_argument("--participants", type=int, default=1,
                   help="ROS processes on the host (each is one participant, ids 0, 1, ...)")
    p.add_argument("--write-profile", type=Path, default=None, metavar="PATH",
                   help="write the UDP-only profile here (for FASTRTPS_DEFAULT_PROFILES_FILE)")
    args = p.parse_args(argv)
    if not 0 <= args.domain_id <= 232 or args.participants < 1:
        p.error("domain_id must be in [0, 232] and --participants at least 1")
    if args.write_profile is not None:
        udp_only_profile(args.write_profile, max(4, args.participants))
    print(json.dumps(dds_ports(args.domain_id, args.participants)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
