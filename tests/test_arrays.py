"""The array idioms give what the sort or loop they replace gives."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from chaosmission.core.arrays import smallest_first


@settings(max_examples=200, deadline=None)
@given(values=st.lists(st.integers(-1, 5), max_size=40), count=st.integers(1, 10))
def test_smallest_first_is_a_stable_argsorts_head(values, count):
    """Ties (many here: few distinct values) keep their order, as a stable sort keeps it."""
    array = np.array(values, dtype=float)
    np.testing.assert_array_equal(smallest_first(array, count),
                                  np.argsort(array, kind="stable")[:count])
