"""The secure transport: Fast DDS TCPv4 with mutual TLS, every process its own certificate.

``keystore``: a certificate authority and one certificate per process, and its checks;
``profiles``: each process's Fast DDS XML profile (its port plan) and the OpenSSL config that makes
listeners demand a client certificate; ``plan``: both together for one graph; ``verify``: that TLS
is a process's only transport; ``links`` and ``watch``: the TCP links and the dead-link watch.

Uses ``ros``; the run's secure branch is ``run.secure``.
"""
