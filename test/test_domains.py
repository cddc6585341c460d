"""ROS domain claims (robofish_ros.files.domains): no two live claims on the machine share a domain."""

from __future__ import annotations

import random
import subprocess
import sys

import pytest

from robofish_ros.files import domains


@pytest.fixture(autouse=True)
def own_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(domains.tempfile, "gettempdir", lambda: str(tmp_path))


HOLD = ("import sys, time; from robofish_ros.files.domains import claim_domain; c = claim_domain(range({lo}, {hi})); "
        "print(c.domain, c.held, flush=True); time.sleep(60)")


def _holder(tmp_path, lo, hi):
    code = f"import tempfile; tempfile.tempdir = {str(tmp_path)!r}; " + HOLD.format(lo=lo, hi=hi)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    domain, held = proc.stdout.readline().split()
    assert held == "True"
    return proc, int(domain)


def test_claims_in_one_process_never_share_a_domain():
    claims = [domains.claim_domain(range(10, 15)) for _ in range(5)]
    assert sorted(c.domain for c in claims) == [10, 11, 12, 13, 14]
    assert all(c.held for c in claims)
    extra = domains.claim_domain(range(10, 15))  # all five held: a domain all the same, not claimed
    assert not extra.held and extra.domain in range(10, 15)
    claims[2].release()
    again = domains.claim_domain(range(10, 15))
    assert again.held and again.domain == claims[2].domain


def test_another_process_claim_is_respected_until_it_dies(tmp_path):
    proc, domain = _holder(tmp_path, 20, 22)
    try:
        for seed in range(8):  # whatever the random order, the other process's domain is not given here
            c = domains.claim_domain(range(20, 22), rng=random.Random(seed))
            assert c.held and c.domain != domain
            c.release()
    finally:
        proc.kill()  # the kernel drops a dead process's lock: no stale claim
        proc.wait()
    both = [domains.claim_domain(range(20, 22)) for _ in range(2)]
    assert {c.domain for c in both} == {20, 21} and all(c.held for c in both)


def test_a_context_manager_releases_its_claim():
    with domains.claim_domain(range(30, 31)) as c:
        assert c.held and c.domain == 30
        assert not domains.claim_domain(range(30, 31)).held
    assert not c.held
    assert domains.claim_domain(range(30, 31)).held


def test_an_unwritable_folder_still_gives_a_domain(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setattr(domains.tempfile, "gettempdir", lambda: str(blocker))  # not a folder: nothing to lock in
    c = domains.claim_domain(range(40, 45))
    assert c.domain in range(40, 45) and not c.held


def test_the_supervisor_claims_its_domain_unless_one_is_given(monkeypatch):
    from robofish_ros.apps.stack import ros_env

    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    env, claim = ros_env()
    assert claim is not None and claim.held and env["ROS_DOMAIN_ID"] == str(claim.domain)
    assert not domains.claim_domain([claim.domain]).held  # nobody else gets it while the supervisor lives
    monkeypatch.setenv("ROS_DOMAIN_ID", "33")
    env, claim = ros_env()
    assert env["ROS_DOMAIN_ID"] == "33" and claim is None


def test_children_given_the_claim_hold_it_after_the_parent_lets_go():
    """The supervisor hands its claim to every node (pass_fds): killed outright, it leaves the domain
    claimed until its last node has stopped."""
    c = domains.claim_domain(range(50, 51))
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"], pass_fds=c.fds())
    try:
        c.release()
        assert not domains.claim_domain(range(50, 51)).held
    finally:
        child.kill()
        child.wait()
    assert domains.claim_domain(range(50, 51)).held

