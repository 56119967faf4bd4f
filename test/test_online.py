"""The learner's stream of scenes: the stable split of scenes into training and validation."""

from deep_learch_ros.learning.online import stable_split
import numpy as np


def test_stable_split_keeps_scenes_where_they_were():
    keys = np.arange(10 ** 9, 10 ** 9 + 200) * 997
    train, val = stable_split(keys, 0.2)
    assert 20 < len(val) < 60 and len(train) + len(val) == 200
    train2, val2 = stable_split(keys[:150], 0.2)
    assert set(keys[val2]) == set(keys[val]) & set(keys[:150])


def test_two_scenes_or_more_always_split_into_both_sides():
    rng = np.random.default_rng(4)
    for _ in range(300):
        keys = rng.integers(1, 2 ** 62, int(rng.integers(2, 7)), dtype=np.int64)
        fraction = float(rng.choice([1e-6, 0.3, 0.5, 0.999999]))
        train, val = stable_split(keys, fraction)
        assert len(train) and len(val), (keys, fraction)
        assert sorted(np.concatenate([train, val])) == list(range(len(keys)))
