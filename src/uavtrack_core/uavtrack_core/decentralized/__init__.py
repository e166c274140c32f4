"""The decentralized team: no base station; each UAV its own EKF, peer links and best-response headings.

``links`` (who hears whom in a step, and the link losses), ``fusion`` (one UAV's EKF over the team's
relayed measurement records: each fused exactly once, late ones by re-filtering from a stored
prior), ``planning`` (a UAV's best response to its neighbours' announced headings), ``simulation``
(the offline team run that the UAV nodes' code equals) and ``metrics`` (per-UAV figures of a run).
The argument for the fusion rule is in ``docs/decentralized.md``.
"""
