"""Every step down the evaluations (generated C → XLA entry by entry → a plain vmap) warns, with
its reason, once per process."""

from __future__ import annotations

import warnings

import jax
import numpy as np
import pytest

from dualarm import fallback
from dualarm.end_effectors.run import native_if_possible
from dualarm.fallback import EvaluationFallbackWarning
from dualarm.native import NativeUnavailableError
from dualarm.native.elementwise import NotUnrollableError, batch_minor


@pytest.fixture(autouse=True)
def fresh():
    fallback.reset()
    yield
    fallback.reset()


def _fallbacks(fn) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn()
    return [str(w.message) for w in caught if issubclass(w.category, EvaluationFallbackWarning)]


def test_a_single_run_without_c_warns_once_with_the_reason():
    def build():
        raise NativeUnavailableError("no C compiler (install gcc, or point DUALARM_CC at one)")

    first = _fallbacks(lambda: native_if_possible(build))
    assert len(first) == 1
    assert "generated C" in first[0] and "no C compiler" in first[0] and "XLA" in first[0]
    assert _fallbacks(lambda: native_if_possible(build)) == []  # once per process
    other = _fallbacks(lambda: native_if_possible(lambda: (_ for _ in ()).throw(
        NotUnrollableError("no C rule for the primitive 'sort'"))))  # fmt: skip
    assert len(other) == 1 and "sort" in other[0]  # another reason is news


def test_batch_minor_warns_when_it_falls_back_to_vmap():
    def loop(x):
        return jax.lax.fori_loop(0, 3, lambda i, y: y * 2.0, x)

    got = []
    messages = _fallbacks(lambda: got.append(jax.vmap(batch_minor(loop))(np.ones((4, 2)))))
    np.testing.assert_array_equal(np.asarray(got[0]), np.full((4, 2), 8.0))
    assert len(messages) == 1 and "entry by entry" in messages[0] and "plain vmap" in messages[0]


def test_the_warning_is_a_filterable_category():
    with warnings.catch_warnings():
        warnings.simplefilter("error", EvaluationFallbackWarning)
        with pytest.raises(EvaluationFallbackWarning, match="because"):
            fallback.warn_fallback("generated C", "XLA", "because")
