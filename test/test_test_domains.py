"""The suite's own DDS isolation: each run and each xdist worker stays in its domain range."""

import pytest
from conftest import _next_domain_id


@pytest.mark.parametrize("worker,count,lo,hi", [("gw0", "2", 41, 55), ("gw1", "2", 56, 70),
                                                ("gw0", "1", 41, 70)])
def test_domains_stay_in_the_runs_share(monkeypatch, worker, count, lo, hi):
    monkeypatch.setenv("RLG_TEST_DOMAINS", "41-70")
    monkeypatch.setenv("PYTEST_XDIST_WORKER", worker)
    monkeypatch.setenv("PYTEST_XDIST_WORKER_COUNT", count)
    ids = {_next_domain_id() for _ in range(200)}
    assert ids == set(range(lo, hi + 1))  # every id of the share is used, no other


def test_a_bad_range_is_refused_with_the_expected_form(monkeypatch):
    monkeypatch.setenv("RLG_TEST_DOMAINS", "70-41")
    with pytest.raises(pytest.UsageError, match="LO <= HI"):
        _next_domain_id()
    monkeypatch.setenv("RLG_TEST_DOMAINS", "lots")
    with pytest.raises(pytest.UsageError, match="expected LO-HI"):
        _next_domain_id()
