import numpy as np
import pytest
import torch
from hypothesis import strategies as st

from lag_hw.geometry import make_transform, so3_exp

# The CI machine's two cores are shared; one intra-op thread keeps these tests polite.
torch.set_num_threads(1)

finite = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
rotvec = st.tuples(finite, finite, finite).map(np.array).filter(lambda w: np.linalg.norm(w) < 3.1)
position = st.tuples(finite, finite, finite).map(np.array)
transforms = st.builds(lambda w, p: make_transform(so3_exp(w), p), rotvec, position)


def random_transform(rng: np.random.Generator, scale: float = 0.3) -> np.ndarray:
    return make_transform(so3_exp(rng.normal(0, 1, 3)), rng.normal(0, scale, 3))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
