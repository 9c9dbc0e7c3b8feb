"""Known-answer tests for stage 8 (utmr.pipeline.grouping)."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from utmr.pipeline.grouping import Markers, distance_mm_to_px, group_candidates, merge_close
from utmr.pipeline.markers import Candidates


def cands(xy, score=None, source=None, size=None):
    xy = np.asarray(xy, float).reshape(-1, 2)
    n = len(xy)
    return Candidates(
        xy=xy,
        score=np.ones(n) if score is None else np.asarray(score, float),
        source=np.zeros(n, int) if source is None else np.asarray(source, int),
        size_px=np.full(n, 3.0) if size is None else np.asarray(size, float),
    )


def test_merges_within_distance_and_not_beyond():
    assert len(group_candidates(cands([[10, 10], [11.5, 10]]), distance_px=2.0)) == 1
    assert len(group_candidates(cands([[10, 10], [12.5, 10]]), distance_px=2.0)) == 2
    assert len(group_candidates(cands([[10, 10], [10, 12.0]]), distance_px=2.0)) == 1, "distance is inclusive"


def test_single_linkage_chains_neighbours():
    chain = cands([[0, 0], [1.5, 0], [3.0, 0], [4.5, 0], [20, 0]])
    markers = group_candidates(chain, distance_px=1.6)
    assert markers.count.tolist() == [4, 1]


def test_score_weighted_centroid_is_exact():
    markers = group_candidates(
        cands([[0, 0], [3, 6]], score=[1.0, 2.0], source=[0, -1], size=[3.0, 6.0]), distance_px=10
    )
    assert markers.xy.tolist() == [[2.0, 4.0]]
    assert markers.score.tolist() == [2.0]
    assert markers.count.tolist() == [2]
    assert markers.size_px.tolist() == [5.0]


def test_zero_scores_still_give_a_position():
    markers = group_candidates(cands([[0, 0], [2, 0]], score=[0.0, 0.0]), distance_px=3)
    assert markers.xy.tolist() == [[1.0, 0.0]]


def test_output_sorted_by_y_then_x():
    markers = group_candidates(cands([[50, 9], [5, 30], [40, 9], [1, 1]]), distance_px=1)
    assert markers.xy.tolist() == [[1, 1], [40, 9], [50, 9], [5, 30]]


def test_deterministic_under_permutation():
    rng = np.random.default_rng(7)
    centres = rng.uniform(0, 300, (12, 2))
    xy = np.repeat(centres, 4, axis=0) + rng.normal(0, 0.7, (48, 2))
    score = rng.uniform(0.5, 1.0, 48)
    source = rng.integers(-1, 3, 48)
    size = rng.uniform(2, 6, 48)
    ref = group_candidates(cands(xy, score, source, size), distance_px=3.0)
    assert len(ref) == 12
    for seed in range(5):
        p = np.random.default_rng(seed).permutation(48)
        got = group_candidates(cands(xy[p], score[p], source[p], size[p]), distance_px=3.0)
        for field in ("xy", "score", "count", "size_px"):
            assert np.array_equal(getattr(got, field), getattr(ref, field)), field


def test_empty_and_bad_distance():
    markers = group_candidates(Candidates.empty(), distance_px=2)
    assert isinstance(markers, Markers) and len(markers) == 0 and markers.xy.shape == (0, 2)
    with pytest.raises(ValueError):
        group_candidates(cands([[0, 0]]), distance_px=-1)


def test_distance_mm_to_px():
    assert distance_mm_to_px(3.0, (0.75, 0.75)) == pytest.approx(4.0)
    assert distance_mm_to_px(3.0, (1.0, 0.5)) == pytest.approx(4.0)
    with pytest.raises(ValueError):
        distance_mm_to_px(3.0, (0.0, 1.0))


def test_components_match_scipy_on_random_clouds():
    rng = np.random.default_rng(11)
    for _ in range(5):
        xy = rng.uniform(0, 60, (150, 2))
        markers = group_candidates(cands(xy), distance_px=3.0)
        pairs = cKDTree(xy).query_pairs(3.0, output_type="ndarray")
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(150, 150))
        k, labels = connected_components(graph, directed=False)
        assert len(markers) == k
        assert sorted(markers.count.tolist()) == sorted(np.bincount(labels).tolist())


def test_few_and_many_candidates_group_alike(monkeypatch):
    """The dense path (plain-Python union-find) and the k-d tree path (numpy) give the same
    markers, bit for bit."""
    import utmr.pipeline.grouping as grouping

    rng = np.random.default_rng(5)
    for n in (2, 40, 120):
        xy = rng.uniform(0, 40, (n, 2))
        dense = group_candidates(cands(xy), distance_px=3.0)
        monkeypatch.setattr(grouping, "_DENSE_MAX", 0)
        tree = group_candidates(cands(xy), distance_px=3.0)
        monkeypatch.undo()
        for a, b in ((dense.xy, tree.xy), (dense.score, tree.score), (dense.count, tree.count),
                     (dense.size_px, tree.size_px)):
            assert a.dtype == b.dtype and np.array_equal(a, b)


def test_a_long_chain_is_one_marker():
    xy = np.column_stack([np.arange(40) * 1.0, np.zeros(40)])[np.random.default_rng(2).permutation(40)]
    markers = group_candidates(cands(xy), distance_px=1.0)
    assert markers.count.tolist() == [40]
    assert markers.xy.tolist() == [[19.5, 0.0]]


def test_markers_that_came_together_are_merged_and_others_left_alone():
    apart = Markers(xy=np.array([[10.0, 10.0], [30.0, 10.0]]), score=np.array([0.5, 0.7]),
                    count=np.array([2, 1]), size_px=np.array([3.0, 4.0]))
    assert merge_close(apart, distance_px=4.0) is apart
    close = Markers(xy=np.array([[10.0, 10.0], [11.0, 10.0], [30.0, 10.0]]), score=np.array([1.0, 3.0, 0.7]),
                    count=np.array([2, 1, 1]), size_px=np.array([3.0, 5.0, 4.0]))
    merged = merge_close(close, distance_px=4.0)
    assert np.allclose(merged.xy, [[10.75, 10.0], [30.0, 10.0]])
    assert merged.score.tolist() == [3.0, 0.7] and merged.count.tolist() == [3, 1]
    assert np.allclose(merged.size_px, [4.5, 4.0])
