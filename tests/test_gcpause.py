"""The collector pause around the hot loops: off inside, restored after, even on an error."""

import gc

import pytest

from rotorwind.gcpause import gc_paused, without_gc


def test_paused_inside_and_restored_after_an_error():
    assert gc.isenabled()

    @without_gc
    def fails():
        assert not gc.isenabled()
        with gc_paused():  # nested: still off, and the outer pause restores
            assert not gc.isenabled()
        assert not gc.isenabled()
        raise ValueError("boom")

    with pytest.raises(ValueError, match="boom"):
        fails()
    assert gc.isenabled()


def test_a_disabled_collector_stays_disabled():
    gc.disable()
    try:
        with gc_paused():
            pass
        assert not gc.isenabled()
    finally:
        gc.enable()
