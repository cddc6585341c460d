"""A ROS domain for every node graph a test starts, claimed through robofish_ros.files.domains.

A second test suite running beside this one on the machine (two fresh clones, a developer's run
beside CI) never gets the same domain: a stack's recorder would otherwise record the other's fish
(fresh-clone run 12: three episode starts for two episodes, bag-eval refused the bag). A domain
is never handed out twice in one process either: a graph the last test killed may linger in
discovery for a while. Claims are held until the process ends (a suite takes a few dozen of 101).
"""

from __future__ import annotations

from robofish_ros.files.domains import DOMAINS, claim_domain

_claims = []


def fresh_domain(candidates=DOMAINS) -> str:
    used = {c.domain for c in _claims}
    claim = claim_domain([d for d in candidates if d not in used] or list(candidates))
    _claims.append(claim)
    return str(claim.domain)
