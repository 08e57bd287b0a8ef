import numpy as np
import pytest

from plant.layout import Layout


def test_offsets_views_and_pack_follow_the_declaration():
    lay = Layout(("a", 3), ("b", 1), ("c", 2))
    assert lay.length == 6
    assert [lay.offset(n) for n in lay.names] == [0, 3, 4]
    arr = lay.pack(a=[1.0, 2.0, 3.0], b=4.0, c=7.0)
    np.testing.assert_array_equal(arr, [1, 2, 3, 4, 7, 7])
    lay.view(arr, "c")[:] = [8.0, 9.0]  # a view writes through
    assert arr[5] == 9.0
    assert lay.element_names() == ["a[0]", "a[1]", "a[2]", "b", "c[0]", "c[1]"]


def test_bad_declarations_and_names_are_refused():
    with pytest.raises(ValueError, match="twice"):
        Layout(("a", 1), ("a", 2))
    with pytest.raises(ValueError, match="size"):
        Layout(("a", 0))
    with pytest.raises(KeyError, match="blocks"):
        Layout(("a", 1)).offset("b")
