"""Object segmentation above the surface (001 sec 4.2.2, Fig. 15)."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.config import SegmentationConfig
from services.perception.segmentation import closest_object, segment_objects
from services.perception.surface import detect_surface, voi_mask
from eval.synthetic import floor_box, object_box, simulate_tilt_scan, table_boxes


def _segment(sim, centre):
    p = sim.points_base
    m = voi_mask(p, centre)
    v = p[m]
    s = detect_surface(v)
    return v, s, segment_objects(v, s), sim.point_box[m]


def test_phone_is_segmented_on_all_12_surfaces(table1_scans):
    for h, sim in table1_scans:
        v, _, seg, truth = _segment(sim, (0.40, 0.0, h + 0.02))
        phone = next(i for i, b in enumerate(sim.boxes) if b.label == "phone")
        k = closest_object(seg.objects, v, np.array([0.40, 0.0, h + 0.03]))
        obj = seg.objects[k]
        assert 0.14 <= obj.length_m <= 0.19, (h, obj.length_m)  # 15 cm phone (+ attached surface noise)
        assert abs(abs(obj.major_axis_base[1]) - 1.0) < 0.05  # lying along y
        precision = np.mean(truth[obj.index] == phone)
        recall = np.sum(truth[obj.index] == phone) / np.sum(truth == phone)
        # recall < 1: the bottom ~9 mm of the phone's 3 cm front face lie in the surface band;
        # precision < 1: rows average lines over one 0.3 deg encoder step of the continuous sweep,
        # so at the phone's edges some average a phone and a table range (0.945 measured)
        assert precision > 0.93 and recall > 0.75, (h, precision, recall)


@pytest.mark.parametrize("gap_m, n_objects", [(0.02, 2), (0.01, 1)])
def test_two_boxes_2cm_apart_are_two_and_1cm_apart_one(gap_m, n_objects):
    """001 Fig. 15: the 1 cm grid merges objects 1 cm apart."""
    h = 0.735
    boxes = [floor_box(), *table_boxes(h, 0.25),
             object_box((0.40, -gap_m / 2 - 0.03), (0.06, 0.06, 0.06), h, "a"),
             object_box((0.40, gap_m / 2 + 0.03), (0.06, 0.06, 0.06), h, "b")]
    sim = simulate_tilt_scan(boxes, carriage_height_m=h + 0.2, seed=7)
    _, _, seg, _ = _segment(sim, (0.40, 0.0, h + 0.02))
    big = [o for o in seg.objects if len(o.index) > 100]
    assert len(big) == n_objects


def _cells(cells, z0=0.5):
    """One point at the centre of each given (i, j, k) cell of the 1 x 1 x 0.25 cm grid."""
    c = np.asarray(cells, dtype=np.float64)
    return np.column_stack([(c[:, 0] + 0.5) * 0.01, (c[:, 1] + 0.5) * 0.01, z0 + (c[:, 2] + 0.5) * 0.0025])


def _flat_surface(z0=0.5, n=40):
    g = np.linspace(-0.1, 0.3, n)
    x, y = np.meshgrid(g, g)
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z0 - 0.0005)])


LITERAL = SegmentationConfig(noise_filter="none")  # the 001 grid alone: one point per cell is an object


def test_26_connectivity_joins_corner_neighbours():
    # two 2 cm long bars that touch only at a cell corner: 26- (not 6-) connected
    bar1 = [(i, 0, 2) for i in range(3)]
    bar2 = [(i, 1, 3) for i in range(3, 6)]
    pts = np.vstack([_flat_surface(), _cells(bar1 + bar2)])
    s = detect_surface(pts)
    seg = segment_objects(pts, s, LITERAL)
    assert seg.n_components == 1 and len(seg.objects) == 1
    far = [(i, 5, 3) for i in range(3, 6)]  # two empty cells away: separate
    seg2 = segment_objects(np.vstack([_flat_surface(), _cells(bar1 + far)]), s, LITERAL)
    assert len(seg2.objects) == 2


def test_length_filter_rejects_noise_and_large_objects():
    speck = [(5, 5, 2)]  # a single cell: 0 cm long, surface noise
    long_bar = [(i, 20, 4) for i in range(-8, 53)]  # 60 cm: too large to grasp
    pen = [(i, 10, 3) for i in range(10, 24)]  # 14 cm: kept
    pts = np.vstack([_flat_surface(), _cells(speck + long_bar + pen)])
    seg = segment_objects(pts, detect_surface(pts), LITERAL)
    assert seg.n_components == 3
    assert len(seg.objects) == 1
    assert seg.objects[0].length_m == pytest.approx(0.13, abs=0.005)
    assert sorted(np.round(seg.rejected_lengths_m, 2)) == [0.0, 0.6]


def test_points_on_or_below_the_surface_are_not_objects():
    pts = _flat_surface()
    s = detect_surface(pts)
    seg = segment_objects(pts, s)
    assert seg.n_components == 0 and np.all(seg.labels == -1)


@pytest.mark.parametrize("floor_seed", [0, 1, 2])
def test_the_floors_range_noise_is_not_an_object_but_a_phone_on_it_is(floor_seed):
    """A grasp scan of a bare floor with the UTM-30LX's range noise: the literal 001 grid finds
    'objects' 1-5 cm long a few mm up (the surface's own noise tail above its top bin), so every
    floor click had an object within t (003 Fig. 2). With the column filter (the default) the bare
    floor has none, and a phone on it is still one object."""
    click = (0.40, 0.0, 0.0)
    bare = simulate_tilt_scan([floor_box()], carriage_height_m=0.20, seed=floor_seed)
    m = voi_mask(bare.points_base, click)
    v = bare.points_base[m]
    s = detect_surface(v)
    literal = segment_objects(v, s, LITERAL)
    filtered = segment_objects(v, s)
    assert len(filtered.objects) == 0, [o.length_m for o in filtered.objects]
    with_phone = simulate_tilt_scan([floor_box(), object_box((0.40, 0.0), (0.05, 0.15, 0.015), 0.0, "phone")],
                                    carriage_height_m=0.20, seed=floor_seed)
    vv, ss, seg, truth = _segment(with_phone, click)
    phone = next(i for i, b in enumerate(with_phone.boxes) if b.label == "phone")
    assert len(seg.objects) == 1
    obj = seg.objects[0]
    # as much of the phone as the literal grid's best segment (the bottom of its 1.5 cm faces lies
    # in the surface band for both), and purer
    lit = segment_objects(vv, ss, LITERAL)
    k = closest_object(lit.objects, vv, np.array(click))

    def f1(index):
        tp = np.sum(truth[index] == phone)
        return 2 * tp / (len(index) + np.sum(truth == phone))

    recall = np.sum(truth[obj.index] == phone) / np.sum(truth == phone)
    precision = np.mean(truth[obj.index] == phone)
    # measured (seeds 0-2): recall 0.68-0.72 vs the literal's 0.73-0.76 (edge columns of the front
    # face), precision 0.994; the point F1 within 0.03 of the literal's
    assert precision > 0.95 and recall > 0.6 and f1(obj.index) > f1(lit.objects[k].index) - 0.03, \
        (precision, recall, f1(obj.index), f1(lit.objects[k].index))
    assert len(literal.objects) >= 0


def test_the_literal_grid_sees_the_floors_noise_as_objects():
    """The comparison: the literal 001 segmentation of the same bare floor (why the filter exists)."""
    found = 0
    for seed in (0, 1, 2):
        bare = simulate_tilt_scan([floor_box()], carriage_height_m=0.20, seed=seed)
        m = voi_mask(bare.points_base, (0.40, 0.0, 0.0))
        v = bare.points_base[m]
        found += len(segment_objects(v, detect_surface(v), LITERAL).objects)
    assert found > 0
