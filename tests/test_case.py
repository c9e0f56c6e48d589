"""The case schema's Python side: replace() validates like a case file."""

import pytest

from chaints.errors import InputError
from chaints.schema.case import Case


def test_replace_validates_and_keeps_the_rest():
    base = Case(n_elements=40, opening=0.087)
    wide = base.replace(opening=0.128)
    assert wide.opening == 0.128 and wide.n_elements == 40 and base.opening == 0.087
    with pytest.raises(InputError, match="key 'n': value 2 is not allowed: must be <= 1"):
        base.replace(n=2)
    with pytest.raises(InputError, match="key 'opening': value 2.0 is not allowed"):
        base.replace(opening=2.0)


def test_velocity_atol_defaults_to_a_floor_and_leaves_the_case_hash_alone():
    from chaints.schema.study import case_hash

    assert Case().velocity_atol() == 1e-8  # = atol at the default
    assert Case(atol=1e-12).velocity_atol() == 1e-8  # the floor
    assert Case(atol=1e-7).velocity_atol() == 1e-7
    assert Case(atol=1e-12, atol_velocity=1e-10).velocity_atol() == 1e-10
    assert Case(atol=1e-12).velocity_atol(atol=1e-6) == 1e-6  # e.g. -ts_atol 1e-6
    # not given: not in the resolved case, so case files of earlier studies keep their
    # names (the hashes as chaints computed them before the key existed: their first 12
    # digits, the names of chaints 0.2.0)
    assert "atol_velocity" not in Case().resolved()
    assert case_hash(Case()) == "700ac0682e2424f9"
    assert case_hash(Case(n=0.5, opening=0.087))[:12] == "24e33a1fb39d"
    given = Case(atol_velocity=1e-7)
    assert given.resolved()["atol_velocity"] == 1e-7
    assert Case(**given.resolved()).resolved() == given.resolved()
    assert case_hash(given) != case_hash(Case())
