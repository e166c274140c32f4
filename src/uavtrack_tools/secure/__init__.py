"""The secure transport (issue 11): Fast DDS TCPv4 with mutual TLS, every process its own certificate.

``keystore``: a certificate authority and one certificate per process, and its checks;
``profiles``: each process's Fast DDS XML profile (its port plan) and the OpenSSL config that makes
listeners demand a client certificate; ``plan``: both together for one run of the graph.
"""
