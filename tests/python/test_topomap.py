"""Topological map: node assigner (3.15), descriptor check, pruning (3.3.4), persistence."""

import json
import math

import numpy as np
import pytest
from bubble_explore.topomap import (
    Candidate,
    Status,
    TopoMap,
    bubble_descriptor,
    dequantize_descriptor,
    descriptor_distance,
    quantize_descriptor,
)
from hypothesis import given, settings
from hypothesis import strategies as st


def _profile(seed, n_tilt=4, n_pan=90):
    rng = np.random.default_rng(seed)
    base = 2.0 + 8.0 * rng.random(n_pan)
    return np.vstack([base * (1 + 0.1 * j) for j in range(n_tilt)])


def test_assign_within_tau_p_is_the_known_node_nearest_first():
    m = TopoMap(tau_p=2.0, use_descriptor=False)
    a = m.add_place((0, 0, 0))
    b = m.add_place((3, 0, 0))
    assert m.assign((0.5, 0.5)).node == a
    assert m.assign((2.9, 0.1)).node == b
    assert m.assign((1.6, 0.0)).node == b  # both within tau_p: the nearer one
    r = m.assign((10, 10))
    assert r.node is None and r.nearest == b
    assert math.isclose(r.distance_m, math.hypot(7, 10))
    assert m.assign((0, 2.0)).node == a  # d <= tau_p is inclusive (3.15)


def test_descriptor_is_heading_invariant_and_separates_places():
    r = _profile(1)
    d0 = bubble_descriptor(r)
    for k in (1, 17, 45):
        assert descriptor_distance(d0, bubble_descriptor(np.roll(r, k, axis=1))) < 1e-6
    assert descriptor_distance(d0, bubble_descriptor(_profile(2))) > 0.35


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 89), st.integers(0, 10_000))
def test_descriptor_roll_property(k, seed):
    r = _profile(seed)
    r[0, seed % 90] = np.inf  # open space counts as max range
    r[1, (seed + 3) % 90] = np.nan  # no measurement takes the parallel mean
    a, b = bubble_descriptor(r), bubble_descriptor(np.roll(r, k, axis=1))
    assert descriptor_distance(a, b) < 1e-5


def test_descriptor_rejects_a_false_loop_closure_and_keeps_a_true_one():
    here = _profile(5)
    elsewhere = _profile(6)
    for use in (False, True):
        m = TopoMap(tau_p=3.0, use_descriptor=use, descriptor_threshold=0.3)
        n = m.add_place((0, 0, 0), descriptor=bubble_descriptor(here))
        false = m.assign((1.0, 0.0), bubble_descriptor(elsewhere))
        true = m.assign((1.0, 0.0), bubble_descriptor(np.roll(here, 7, axis=1)))
        assert true.node == n
        if use:
            assert false.node is None and false.rejected_by_descriptor
        else:
            assert false.node == n


def test_prune_marks_directions_to_known_places_and_adds_untraversed_edges():
    m = TopoMap(tau_p=1.5, use_descriptor=False, prune_angle=math.radians(20))
    a = m.add_place((0, 0, 0))
    b = m.add_place((5, 0, 0))
    c = m.add_place((0, 5, 0))
    m.add_edge(a, c, traversed=True)
    m.place(a).candidates = [
        Candidate(heading=0.0, utility=3.0),  # -> b (5 m ahead): pruned, edge a-b untraversed
        Candidate(heading=math.pi / 2 + 0.1, utility=2.0),  # along the traversed edge a-c
        Candidate(heading=math.pi, utility=1.0),  # open: stays
        Candidate(heading=-math.pi / 2, utility=5.0, free_range=2.0),  # capped step: stays
    ]
    pruned = m.prune(a, step=5.0, margin=0.5)
    st_ = [cd.status for cd in m.place(a).candidates]
    assert sorted(pruned) == [0, 1]
    assert st_ == [Status.PRUNED, Status.PRUNED, Status.UNEXPLORED, Status.UNEXPLORED]
    assert m.place(a).candidates[0].target == b
    assert m.graph.has_edge(a, b) and not m.graph.edges[a, b]["traversed"]
    assert m.graph.edges[a, c]["traversed"]
    assert m.best_candidate(a) == 3  # highest utility among the unexplored
    assert m.best_candidate(a, utility=lambda n, cd: -cd.utility) == 2
    assert m.path(b, c) == [b, a, c]


def test_edges_carry_direction_and_displacement():
    m = TopoMap()
    a = m.add_place((1, 1, 0))
    b = m.add_place((1, 4, 0))
    m.add_edge(a, b)
    e = m.graph.edges[a, b]
    assert e["displacement"] == [0.0, 3.0] and math.isclose(e["heading"], math.pi / 2)
    assert e["length"] == 3.0 and e["traversed"]
    m.add_edge(a, b, traversed=False)  # once traversed, stays traversed
    assert m.graph.edges[a, b]["traversed"]


def test_save_load_round_trip_json_and_npz_without_pickle(tmp_path):
    m = TopoMap(tau_p=2.5, use_descriptor=True, descriptor_threshold=0.2)
    a = m.add_place(
        (0, 0, 0.3),
        descriptor=bubble_descriptor(_profile(3)),
        slope={"theta": np.array([0.1, 0.2]), "lambda1": np.array([1.0, np.inf])},
        ranges=_profile(3).astype(np.float32),
        footprint=np.array([[0, 0], [1, 0], [0, 1]], np.float32),
        true_pose=np.array([0.1, 0.0, 0.3]),
    )
    m.place(a).candidates = [
        Candidate(1.0, 2.0, free_range=math.inf),
        Candidate(2.0, 1.0, 3.0, status=Status.FAILED),
    ]
    b = m.add_place((4, 0, 0), descriptor=bubble_descriptor(_profile(4)))
    m.add_edge(a, b, traversed=False)
    m.mark_edge_failed(a, b)
    m.save(tmp_path, extra={"k": [1, 2]})
    doc = json.loads((tmp_path / "map.json").read_text())
    assert doc["nodes"][0]["candidates"][0]["free_range"] is None  # inf as JSON null
    with np.load(tmp_path / "map.npz", allow_pickle=False) as z:
        assert "descriptor_0" in z.files and "slope_0_lambda1" in z.files
    m2, extra = TopoMap.load(tmp_path)
    assert extra == {"k": [1, 2]}
    assert m.same_as(m2)
    assert m2.mother == a and m2.tau_p == 2.5 and m2.graph.edges[a, b]["failed"]
    assert np.isposinf(m2.place(a).slope["lambda1"][1])
    assert np.array_equal(m2.place(a).ranges, m.place(a).ranges)
    assert m2.add_place((9, 9, 0)) == 2  # ids continue


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match="map.json"):
        TopoMap.load(tmp_path)
    (tmp_path / "map.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        TopoMap.load(tmp_path)
    (tmp_path / "map.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="format"):
        TopoMap.load(tmp_path)


def test_bad_arguments():
    with pytest.raises(ValueError, match="tau_p"):
        TopoMap(tau_p=0)
    with pytest.raises(ValueError, match="ranges"):
        bubble_descriptor(np.zeros(5))
    with pytest.raises(KeyError, match="node 3"):
        TopoMap().place(3)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_quantized_descriptor_keeps_values_within_1p5_percent_and_its_distances(seed):
    a = bubble_descriptor(_profile(seed), rows=4, harmonics=12, max_range=30.0)
    b = bubble_descriptor(_profile(seed + 1), rows=4, harmonics=12, max_range=30.0)
    qa, qb = quantize_descriptor(a), quantize_descriptor(b)
    assert qa.dtype == np.uint8 and qa.shape == a.shape
    back = dequantize_descriptor(qa)
    # half a step of log(1 + 100 / 0.05) / 255: <= 1.5 % of (5 cm + value)
    assert np.all(np.abs(back - a) <= 0.0151 * (0.05 + a))
    assert descriptor_distance(qa, a) < 0.02
    assert abs(descriptor_distance(qa, qb) - descriptor_distance(a, b)) < 0.03


def test_pack_holds_the_map_in_exactly_nbytes(tmp_path):
    from bubble_explore.topomap import SEEN_BINS, seen_ring

    m = TopoMap(tau_p=1.0)
    for k in range(4):
        cands = [Candidate(heading=0.1 * j, utility=float(j), free_range=3.0) for j in range(k + 1)]
        desc = quantize_descriptor(bubble_descriptor(np.exp(_profile(k)), rows=3, harmonics=8))
        m.add_place((2.0 * k, 0.0, 0.0), candidates=cands, descriptor=desc)
    for k in range(3):
        m.add_edge(k, k + 1, traversed=k != 1)
    m.place(0).candidates[0].status = Status.FAILED
    ang = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    fp = np.stack([2.0 + 8 * np.cos(ang), 3 * np.sin(ang)], 1)  # an ellipse around (2, 0)
    m.place(1).seen_ring = seen_ring((2.0, 0.0), fp, 5.0)
    r = m.place(1).seen_ring
    assert r.dtype == np.uint8 and r.shape == (SEEN_BINS,)
    assert r[0] == 50 and r[9] < 31  # east clipped to 5 m, north 3 m (bin minimum)
    m.save(tmp_path)
    back, _ = TopoMap.load(tmp_path)
    assert np.array_equal(back.place(1).seen_ring, r) and back.place(0).seen_ring is None
    packed = m.pack()
    assert sum(a.nbytes for a in packed.values()) == m.nbytes(footprints=False)
    assert packed["poses"].shape == (4, 3) and np.allclose(packed["poses"][:, 0], [0, 2, 4, 6])
    c = packed["candidates"]
    assert len(c) == 1 + 2 + 3 + 4 and c["status"][0] == 3
    assert packed["counts"].tolist() == [1, 2, 3, 4] and "ids" not in packed
    assert np.allclose(c["heading"], [0.1 * j for k in range(4) for j in range(k + 1)], atol=1e-3)
    assert len(packed["moves"]) == 0  # no candidate has a preferred length or a via point
    e = packed["edges"]
    assert len(e) == 3 and sorted(zip(e["i"].tolist(), e["j"].tolist())) == [(0, 1), (1, 2), (2, 3)]
    assert sorted(e["flags"].tolist()) == [0, 1, 1]  # traversed bit


def test_pack_stores_moves_and_ids_only_where_needed():
    m = TopoMap(tau_p=1.0)
    for k in range(3):
        m.add_place((3.0 * k, 1.0, 0.0), candidates=[Candidate(heading=0.0, utility=1.0)])
    m.place(1).candidates.append(Candidate(heading=1.0, utility=2.0, length=2.5, via=(3.5, 1.8)))
    m.add_edge(0, 2)
    base = m.nbytes(footprints=False)
    packed = m.pack()
    assert sum(a.nbytes for a in packed.values()) == base
    mv = packed["moves"]
    assert mv["candidate"].tolist() == [2]  # the second candidate of place 1, in place order
    assert float(mv["length"][0]) == 2.5 and np.allclose(mv["via"][0], [0.5, 0.8], atol=1e-3)
    m.graph.remove_node(1)  # ids 0, 2: stored, 2 bytes a place
    packed = m.pack()
    assert packed["ids"].tolist() == [0, 2]
    assert sum(a.nbytes for a in packed.values()) == m.nbytes(footprints=False)
    m.place(0).candidates = [Candidate(heading=0.0, utility=1.0)] * 256
    with pytest.raises(ValueError, match="place 0 has more than 255"):
        m.pack()


def test_dequantize_is_the_formula_for_every_code():
    from bubble_explore.topomap import DESCRIPTOR_LOG_MAX, DESCRIPTOR_Q_SCALE, dequantize_descriptor

    q = np.random.default_rng(3).integers(0, 256, size=(6, 16)).astype(np.uint8)
    want = DESCRIPTOR_Q_SCALE * np.expm1(q.astype(np.float64) / 255.0 * DESCRIPTOR_LOG_MAX)
    assert np.array_equal(dequantize_descriptor(q), want)
    assert dequantize_descriptor(np.uint8(0)) == 0.0
    assert dequantize_descriptor(np.uint8(255)) == pytest.approx(100.0)
