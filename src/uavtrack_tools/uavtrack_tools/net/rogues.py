"""Rogue hosts on the harness's network: hosts that are not part of the run, each with its own namespace
and address on the bridge, running a rogue participant (``rogue``) on the run's domain from before the
run starts until it has ended, and counting what it got in and out.

Kinds (``KINDS``), every one of them listening to every topic and publishing yaw = pi on
``/uav1/cmd_heading`` (the attacker the plain transport lets steer a UAV):

* ``stock_multicast``: the stock Fast DDS transports (UDP, shared memory) with ``SUBNET`` discovery;
* ``stock_unicast``: the same, with ``ROS_STATIC_PEERS`` = every host of the run;
* ``plain_tcp``: TCPv4 without TLS to the secure port plan's listeners;
* ``tls_no_certificate``: TLS to them, offering no certificate;
* ``tls_other_ca``: TLS with a certificate of another CA;
* ``tls_unlisted``: TLS with a certificate of the run's own CA whose name (``intruder``) is in no
  process's place in the plan. TLS checks only the CA, so without ``--firewall`` it is a member;
  with it, a listener accepts TCP only from the plan's addresses (``secure_hosts``).

The TCP kinds need the secure plan's listeners (``--secure``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from uavtrack_tools.ros.domains import PROFILE_VARIABLES
from uavtrack_tools.secure import keystore as ks
from uavtrack_tools.secure.profiles import profile_xml, tls_block

KINDS = ("stock_multicast", "stock_unicast", "plain_tcp", "tls_no_certificate", "tls_other_ca", "tls_unlisted")
TCP_KINDS = KINDS[2:]
UNLISTED_NAME = "intruder"
READY_TIMEOUT_S = 60.0


def host_name(kind: str) -> str:
    return f"rogue_{kind}"


def environment(kind: str, base: dict, workdir: Path, listeners, run_addresses: list[str],
                keystore: Path | None) -> dict:
    """The rogue's variables: ``base`` (the run's domain) without any profile, plus its kind's transport."""
    env = {k: v for k, v in base.items() if k not in PROFILE_VARIABLES and k not in ("OPENSSL_CONF", "ROS_STATIC_PEERS")}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    if kind == "stock_unicast":
        env["ROS_STATIC_PEERS"] = ";".join(run_addresses)
    if kind not in TCP_KINDS:
        return env
    if kind == "plain_tcp":
        tls = None
    elif kind == "tls_no_certificate":
        tls = tls_block(None, None, None)
    elif kind == "tls_other_ca":
        other = workdir / "other_ca"
        if not (other / ks.CA_FILE).exists():
            ks.create_keystore(other, ["rogue"], ca_name="another CA")
        tls = tls_block(ks.key_path(other, "rogue"), ks.cert_path(other, "rogue"), None)
    else:
        tls = tls_block(ks.key_path(keystore, UNLISTED_NAME), ks.cert_path(keystore, UNLISTED_NAME),
                        keystore / ks.CA_FILE)
    profile = workdir / f"rogue_{kind}.xml"
    profile.write_text(profile_xml(None, list(listeners), tls))
    return {**env, **{v: str(profile) for v in PROFILE_VARIABLES}}


@dataclass
class Rogue:
    kind: str
    host: object                  # netns.Host
    process: subprocess.Popen
    output: Path

    def text(self) -> str:
        return self.output.read_text(errors="replace") if self.output.exists() else ""


def launch(kind: str, host, env: dict, workdir: Path, steps: int) -> Rogue:
    """The rogue of ``kind`` started on ``host`` (a ``netns.Host``); ``wait_ready`` waits for it."""
    output = workdir / f"rogue_{kind}.out"
    with open(output, "wb") as out:
        proc = subprocess.Popen([*host.exec_prefix(), sys.executable, "-m", "uavtrack_tools.net.rogue",
                                 "--inject", "1", "--steps", str(steps)], env=env, stdin=subprocess.DEVNULL,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    return Rogue(kind, host, proc, output)


def wait_ready(started: list[Rogue], timeout_s: float = READY_TIMEOUT_S) -> None:
    """Until each rogue has said it is ready (its endpoints exist); RuntimeError if one exits or the
    timeout passes."""
    deadline = time.monotonic() + timeout_s
    for rogue in started:
        while "rogue ready" not in rogue.text():
            if rogue.process.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"rogue {rogue.kind} did not start: {rogue.text()[-500:]}")
            time.sleep(0.05)


def stop(rogue: Rogue) -> dict:
    """SIGTERM it; its counts (``received`` per topic, ``published``, ``matched``) and address."""
    if rogue.process.poll() is None:
        os.killpg(rogue.process.pid, signal.SIGTERM)
    try:
        rogue.process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(rogue.process.pid, signal.SIGKILL)
        rogue.process.wait()
    counts = {"received": None, "published": None, "matched": None}
    for line in reversed(rogue.text().splitlines()):
        if line.startswith("{"):
            counts = json.loads(line)
            break
    return {"address": rogue.host.address, **counts}
