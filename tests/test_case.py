"""The case schema's Python side: replace() validates like a case file."""

import pytest

from chaints.case import Case
from chaints.errors import InputError


def test_replace_validates_and_keeps_the_rest():
    base = Case(n_elements=40, opening=0.087)
    wide = base.replace(opening=0.128)
    assert wide.opening == 0.128 and wide.n_elements == 40 and base.opening == 0.087
    with pytest.raises(InputError, match="key 'n': value 2 is not allowed: must be <= 1"):
        base.replace(n=2)
    with pytest.raises(InputError, match="opening: value 2.0 is not allowed"):
        base.replace(opening=2.0)
