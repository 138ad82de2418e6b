"""The validation tier's record is current: every validation test (``@pytest.mark.validate``)
has an entry in ``record.json`` that passed, and none of the files it covers changed since
(their digest). When this fails after a change of covered code, rerun the validation:
``bash scripts/validate.sh`` (it rewrites the entries of the tests it ran; commit the record with
the change)."""

from __future__ import annotations

import pytest

from tests.validation import record

#: validation tests whose last recorded run failed for a reason the record documents and an
#: issue tracks: their entry must still exist, carry provenance and match the covered code's
#: digest, but its outcome is expected to be "failed" (strict: a passing rerun fails this test
#: until the entry is taken off this list)
KNOWN_FAILING = {
    "tests/workflows/calibration/test_recovery.py::"
    "test_recovers_a_synthetic_reference_within_its_bootstrap_errors": (
        "off the grid nodes (truth gamma 1.2, E x 0.9) the fit on one disordered 514-sphere "
        "packing runs along the gamma-E valley to the grid edge: gamma_opt 0.7, E x 0.998 "
        "(bootstrap s.e. 0.11 and 0.029); gamma is not identified there (issue 24 item 1)"
    ),
}


def _outcome_params():
    return [
        pytest.param(k, marks=pytest.mark.xfail(strict=True, reason=KNOWN_FAILING[k]))
        if k in KNOWN_FAILING
        else k
        for k in sorted(record.COVERS)
    ]


@pytest.fixture(scope="module")
def rec():
    if not record.RECORD.is_file():
        pytest.fail(f"no validation record ({record.RECORD}): run bash scripts/validate.sh")
    return record.load()


def test_every_validation_test_has_a_cover_list_and_an_entry(rec):
    tests = record.validation_tests()
    assert len(tests) >= 6
    assert sorted(tests) == sorted(record.COVERS), "COVERS must list exactly the validate tests"
    missing = sorted(set(tests) - set(rec["tests"]))
    assert not missing, f"not in the record (run bash scripts/validate.sh): {missing}"


@pytest.mark.parametrize("key", sorted(record.COVERS))
def test_entry_has_provenance(rec, key):
    entry = rec["tests"].get(key)
    if entry is None:
        pytest.fail(f"{key}: not in the record")
    assert entry["date"] and len(entry["commit"]) == 40 and entry["working_tree"]
    assert entry["machine"]["cores"] >= 1 and entry["machine"]["cpu"]


@pytest.mark.parametrize("key", _outcome_params())
def test_entry_passed_with_its_values(rec, key):
    entry = rec["tests"].get(key)
    if entry is None:
        pytest.fail(f"{key}: not in the record")
    assert entry["outcome"] == "passed", (key, entry["cases"])
    for case in entry["cases"].values():
        assert case["outcome"] == "passed"
        for v in case["values"]:  # the stored numbers satisfy their stored tolerances
            if v["relation"] == "<=":
                assert v["value"] <= v["tolerance"], v
            elif v["relation"] == ">=":
                assert v["value"] >= v["tolerance"], v
            else:
                assert abs(v["value"]) <= v["tolerance"], v
    assert any(c["values"] for c in entry["cases"].values()), f"{key}: records no value"


@pytest.mark.parametrize("key", sorted(record.COVERS))
def test_covered_code_unchanged_since_the_record(rec, key):
    entry = rec["tests"].get(key)
    if entry is None:
        pytest.fail(f"{key}: not in the record")
    assert entry["covers"] == record.COVERS[key], f"{key}: its cover list changed"
    assert entry["digest"] == record.digest(key), (
        f"{key}: covered files changed since its validation run of {entry['date']} "
        f"(commit {entry['commit'][:10]}); rerun bash scripts/validate.sh and commit record.json"
    )
