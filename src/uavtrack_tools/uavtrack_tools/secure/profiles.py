"""Fast DDS XML profiles for TLS over TCPv4 only, and the OpenSSL config that makes listeners
demand a client certificate.

What this rests on (Fast DDS 2.14 from the PyPI wheels, OpenSSL 1.1.1k bundled):

* ``<useBuiltinTransports>false</useBuiltinTransports>`` and one TCPv4 ``transport_descriptor``
  with ``<tls>``: no UDP, no shared memory. rmw_fastrtps adds shared-memory and UDP transports
  of its own when ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, so a secure process runs with
  ``SUBNET`` (``SECURE_DISCOVERY_RANGE``), which leaves the XML's transports alone.
* Fast DDS never makes the accepting side of a TLS connection ask for the client's
  certificate (its ``verify_mode`` is applied to the connecting side only): ``OPENSSL_CONF``
  pointing at ``openssl_config_text()`` (``VerifyMode = Require``) does, for every SSL context
  of the process.
* A process that accepts connections listens on a port of its own; DDS does not relay discovery,
  so each pair of processes that talk is connected directly, and listed in exactly one side's
  initial peers (listing both ways stalled). Who connects to whom is ``plan``'s.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

SECURE_DISCOVERY_RANGE = "SUBNET"
TRANSPORT_ID = "uavtrack_tls"
INITIAL_ANNOUNCEMENTS = 150          # 100 ms apart
NAMESPACE = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"


@dataclass(frozen=True)
class Endpoint:
    """One process of the plan: its name (its certificate's), host address and listening port (None:
    it listens nowhere and only connects). ``pinned``: the address was given for this process (its
    certificate then names it, and a host other than that address refuses the certificate)."""

    name: str
    address: str
    port: int | None
    pinned: bool = False


def tcp_locator(endpoint: Endpoint) -> str:
    return (f"<locator><tcpv4><address>{escape(endpoint.address)}</address>"
            f"<physical_port>{endpoint.port}</physical_port></tcpv4></locator>")


def tls_block(key_file: Path | None, cert_file: Path | None, ca_file: Path | None) -> str:
    """The ``<tls>`` element: our key and certificate, peers verified against the CA. ``None`` for the
    files gives a TLS client with no certificate that verifies nothing (used by the tests' rogues)."""
    parts = []
    if key_file is not None:
        parts.append(f"<private_key_file>{escape(str(key_file))}</private_key_file>")
    if cert_file is not None:
        parts.append(f"<cert_chain_file>{escape(str(cert_file))}</cert_chain_file>")
    if ca_file is not None:
        parts.append(f"<verify_file>{escape(str(ca_file))}</verify_file>")
        parts.append("<verify_mode><verify>VERIFY_PEER</verify><verify>VERIFY_FAIL_IF_NO_PEER_CERT</verify>"
                     "</verify_mode>")
    else:
        parts.append("<verify_mode><verify>VERIFY_NONE</verify></verify_mode>")
    parts.append("<options><option>DEFAULT_WORKAROUNDS</option><option>NO_COMPRESSION</option>"
                 "<option>NO_SSLV2</option><option>NO_SSLV3</option><option>NO_TLSV1</option>"
                 "<option>NO_TLSV1_1</option></options>")
    return "<tls>" + "".join(parts) + "</tls>"


def profile_xml(own: Endpoint | None, peers: list[Endpoint], tls: str | None, interface: str | None = None) -> str:
    """A participant profile (the default one) on TCPv4 only: listening on ``own.port`` (no listener
    when ``own`` or its port is None), connecting to ``peers``, over TLS when ``tls`` is a ``tls_block`` (plain
    TCP when None: only the tests' rogues use that). Heartbeat timing as uavtrack's default profile
    (``data/fastdds_profile.xml``); the initial announcements last 15 s, not 3: a process's refused first
    TCP attempt is retried on its next send to that peer, and a run's listeners come up one by one after
    the processes that connect to them (``plan.start_stages``), so the retries stay 100 ms apart."""
    listen = f"<listening_ports><port>{own.port}</port></listening_ports>" if own and own.port is not None else ""
    # an empty <initialPeersList/> is an XML error, and on any XML error Fast DDS silently falls back to
    # its default transports (UDP and shared memory): the element is left out when there are no peers
    whitelist = (f"\n      <interfaceWhiteList><address>{escape(interface)}</address></interfaceWhiteList>"
                 if interface else "")
    peers_xml = (f"<initialPeersList>{''.join(tcp_locator(p) for p in peers)}</initialPeersList>"
                 if peers else "")
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by uavtrack_tools.secure for {escape(own.name) if own else "a client"}: TCPv4{" + TLS" if tls else ""} only -->
<profiles xmlns="{NAMESPACE}">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>{TRANSPORT_ID}</transport_id>
      <type>TCPv4</type>
      {listen}{whitelist}
      <enable_tcp_nodelay>true</enable_tcp_nodelay>
      {tls or ""}
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="uavtrack_secure_participant" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>{TRANSPORT_ID}</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          <initialAnnouncements><count>{INITIAL_ANNOUNCEMENTS}</count><period><nanosec>100000000</nanosec></period></initialAnnouncements>
        </discovery_config>
        {peers_xml}
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="uavtrack_writer" is_default_profile="true">
    <times><heartbeatPeriod><nanosec>100000000</nanosec></heartbeatPeriod></times>
  </data_writer>
</profiles>
"""


def openssl_config_text() -> str:
    """``OPENSSL_CONF`` for every secure process: a TLS server demands the client's certificate
    (``VerifyMode = Require``: no certificate, or one that does not verify against the CA, fails
    the handshake), and nothing older than TLS 1.2 is spoken."""
    return """# written by uavtrack_tools.secure: given to every secure process as OPENSSL_CONF
openssl_conf = uavtrack_openssl_init

[uavtrack_openssl_init]
ssl_conf = uavtrack_ssl

[uavtrack_ssl]
system_default = uavtrack_tls

[uavtrack_tls]
MinProtocol = TLSv1.2
VerifyMode = Require
"""
