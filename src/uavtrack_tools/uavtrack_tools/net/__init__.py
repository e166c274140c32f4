"""The graph across hosts: network namespaces and their bridge (``netns``), packet loss, cuts and port
firewalls (``linkfaults``), Fast DDS's UDP ports and profile (``ddsnet``), and ``run_multihost``: every
process of a run on a host of its own (``multihost``), over TLS with each process at its host's address
(``secure_hosts``), with rogue hosts beside the run (``rogues``, running the participant ``rogue``).

Uses ``run`` (a run with a launcher that enters each host), ``secure`` and ``ros``; used by ``cli`` and the
scripts.
"""
