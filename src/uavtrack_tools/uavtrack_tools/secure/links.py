"""The TCP links of a process and how long each has been silent (Linux sock_diag netlink, ``tcp_info``).

Why: Fast DDS 2.14 can leave a TCP link dead for good right after it connects (the race described
in ``plan.start_stages``): the socket stays ESTABLISHED and nothing crosses it again. A live link
between two participants carries discovery announcements every second (``leaseAnnouncement``) and
writer heartbeats, so a link silent both ways for several seconds, with nothing waiting in its send
queue, is a dead one (a link the network has cut is silent too, but its sender's data waits there,
unacknowledged: an outage it recovers from, not a dead link).

A process in another network namespace (a host of the multi-host harness) is looked at through a
netlink socket opened in its namespace (``setns`` in a short-lived thread; needs root there).
"""

from __future__ import annotations

import ctypes
import os
import socket
import struct
import threading
from dataclasses import dataclass

from uavtrack_tools.secure.verify import socket_inodes

NETLINK_SOCK_DIAG = 4
SOCK_DIAG_BY_FAMILY = 20
NLM_F_REQUEST, NLM_F_DUMP = 0x1, 0x300
NLMSG_ERROR, NLMSG_DONE = 2, 3
INET_DIAG_INFO = 2
TCP_ESTABLISHED = 1
NLMSG_HEADER = struct.Struct("=IHHII")               # length, type, flags, seq, pid
#: inet_diag_req_v2: family, protocol, ext, pad, states; inet_diag_sockid: sport, dport (big-endian),
#: src, dst (16 bytes each), interface, cookie (2 x u32)
REQUEST = struct.Struct("=BBBBI")
SOCKID = struct.Struct("!HH16s16s")
#: inet_diag_msg: family, state, timer, retrans, sockid (48 bytes), expires, rqueue, wqueue, uid, inode
DIAG_MSG = struct.Struct("=BBBB48sIIIII")
#: tcp_info: last_data_sent, last_ack_sent, last_data_recv (ms ago) at byte 44; bytes_acked, bytes_received at 120
TCPI_LAST_DATA = struct.Struct("=III")
TCPI_BYTES = struct.Struct("=QQ")
CLONE_NEWNET = 0x40000000


@dataclass(frozen=True)
class Link:
    """One ESTABLISHED TCP socket: its ends (IPv4 address, port), the ms since data was last sent and
    received on it, the bytes acknowledged by the peer and received, and the bytes sent but not yet
    acknowledged (``send_queue``)."""

    local: tuple[str, int]
    remote: tuple[str, int]
    inode: int
    idle_sent_ms: int
    idle_received_ms: int
    bytes_acked: int
    bytes_received: int
    send_queue: int = 0

    @property
    def idle_s(self) -> float:
        return min(self.idle_sent_ms, self.idle_received_ms) / 1000.0


def namespace_of(pid: int | None) -> int:
    """The inode of ``pid``'s network namespace (None: this thread's)."""
    return os.stat(f"/proc/{'thread-self' if pid is None else pid}/ns/net").st_ino


def _sock_diag_socket(pid: int | None) -> socket.socket:
    """A sock_diag netlink socket in ``pid``'s network namespace (None or the same: this thread's)."""
    if pid is None or namespace_of(pid) == namespace_of(None):
        return socket.socket(socket.AF_NETLINK, socket.SOCK_DGRAM, NETLINK_SOCK_DIAG)
    made: dict = {}

    def inside() -> None:       # only this thread enters the namespace; the socket stays bound to it
        libc = ctypes.CDLL(None, use_errno=True)
        try:
            fd = os.open(f"/proc/{pid}/ns/net", os.O_RDONLY)
        except OSError as exc:
            made["error"] = exc
            return
        try:
            if libc.setns(fd, CLONE_NEWNET) != 0:
                err = ctypes.get_errno()
                made["error"] = OSError(err, f"setns into the network namespace of pid {pid}: {os.strerror(err)}")
            else:
                made["socket"] = socket.socket(socket.AF_NETLINK, socket.SOCK_DGRAM, NETLINK_SOCK_DIAG)
        finally:
            os.close(fd)

    thread = threading.Thread(target=inside, daemon=True)
    thread.start()
    thread.join()
    if "socket" not in made:
        raise made.get("error", OSError("no sock_diag socket"))
    return made["socket"]


def established_tcp_links(pid: int | None = None) -> list[Link]:
    """Every ESTABLISHED IPv4 TCP socket of this host (network namespace), or of ``pid``'s, with its
    ``tcp_info``."""
    request = REQUEST.pack(socket.AF_INET, socket.IPPROTO_TCP, 1 << (INET_DIAG_INFO - 1), 0, 1 << TCP_ESTABLISHED)
    request += SOCKID.pack(0, 0, bytes(16), bytes(16)) + struct.pack("=III", 0, 0, 0)
    message = NLMSG_HEADER.pack(NLMSG_HEADER.size + len(request), SOCK_DIAG_BY_FAMILY, NLM_F_REQUEST | NLM_F_DUMP,
                                1, 0) + request
    links = []
    with _sock_diag_socket(pid) as nl:
        nl.sendto(message, (0, 0))
        while True:
            data = nl.recv(1 << 16)
            offset = 0
            while offset + NLMSG_HEADER.size <= len(data):
                length, kind, _, _, _ = NLMSG_HEADER.unpack_from(data, offset)
                if kind == NLMSG_DONE:
                    return links
                if kind == NLMSG_ERROR:
                    (errno,) = struct.unpack_from("=i", data, offset + NLMSG_HEADER.size)
                    raise OSError(-errno, "sock_diag request refused")
                if kind == SOCK_DIAG_BY_FAMILY:
                    link = _parse(data[offset + NLMSG_HEADER.size:offset + length])
                    if link is not None:
                        links.append(link)
                offset += (length + 3) & ~3


def _parse(body: bytes) -> Link | None:
    _, _, _, _, sockid, _, _, send_queue, _, inode = DIAG_MSG.unpack_from(body)
    sport, dport, src, dst = SOCKID.unpack_from(sockid)
    offset = DIAG_MSG.size
    while offset + 4 <= len(body):
        length, kind = struct.unpack_from("=HH", body, offset)
        if length < 4:
            break
        if kind == INET_DIAG_INFO and length - 4 >= 136:
            info = offset + 4
            sent, _, received = TCPI_LAST_DATA.unpack_from(body, info + 44)
            acked, got = TCPI_BYTES.unpack_from(body, info + 120)
            return Link((socket.inet_ntoa(src[:4]), sport), (socket.inet_ntoa(dst[:4]), dport), inode,
                        sent, received, acked, got, send_queue)
        offset += (length + 3) & ~3
    return None


def links_of(pid: int, links: list[Link] | None = None) -> list[Link]:
    """The ESTABLISHED TCP links process ``pid`` holds ([] once it is gone); ``links``: its namespace's."""
    try:
        mine = {int(inode) for inode in socket_inodes(pid)}
        every = established_tcp_links(pid) if links is None else links
    except OSError:
        return []
    return [link for link in every if link.inode in mine]


def silent_links(pid: int, remote_ports: set[int], silent_s: float, links: list[Link] | None = None) -> list[Link]:
    """``pid``'s links to one of ``remote_ports`` on which nothing was sent or received for ``silent_s``
    and nothing waits to be acknowledged (a dead link, not a cut one)."""
    return [link for link in links_of(pid, links)
            if link.remote[1] in remote_ports and link.idle_s >= silent_s ]
