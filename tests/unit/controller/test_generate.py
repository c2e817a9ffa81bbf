"""Generated fields: reproducible, passable with the body's half-width plus a margin, a bent
collision-free start, every feature kind, and parameter errors that name the key."""

import copy

import numpy as np
import pytest

from controller.kinematics import link_angles, link_rectangles
from controller.model import constraint_rows
from controller.robot import RobotParams
from controller.world import geometry as geo
from controller.world.field import FieldError, field_from_dict, load_field, self_intersecting
from controller.world.generate import KINDS, GeneratorError, dumps, generate
from controller.world.passability import clearance_at, head_path, sample_times

ROBOT = RobotParams()


@pytest.fixture(scope="module")
def fields():
    return {(k, s): generate(k, s) for k in KINDS for s in range(3)}


def test_same_seed_same_bytes_other_seed_other_field():
    a, b = dumps(generate("zigzag", 11)), dumps(generate("zigzag", 11))
    assert a == b
    assert dumps(generate("zigzag", 12)) != a
    assert dumps(generate("corridor", 11)) != a


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_kind_is_passable_with_a_bent_collision_free_start(fields, kind):
    for seed in range(3):
        doc = fields[(kind, seed)]
        f = field_from_dict(doc)
        g = doc["generator"]
        assert g["kind"] == kind and g["seed"] == seed and "params" in g
        radius = ROBOT.body_width / 2 + g["params"]["margin"]
        # The head path, densified, keeps the radius from every obstacle at every sampled time:
        # checked here from the exact geometry, independently of the generator's grid.
        s = np.linspace(0, 1, 40)[:, None]
        pts = np.vstack([a + s * (b - a) for a, b in zip(f.path[:-1], f.path[1:], strict=True)])
        times = np.r_[sample_times(f.world), np.linspace(0, 200, 41)]
        assert clearance_at(f.world, pts, times).min() >= radius - 1e-9
        np.testing.assert_allclose(f.path[0], f.head[:2])
        np.testing.assert_allclose(f.path[-1], f.goal_center)
        # Start: bent (far from the singular straight or evenly curved body), clear of obstacles.
        A, _ = constraint_rows(link_angles(f.q0), ROBOT.l)
        assert np.linalg.det(A.T @ A) > 0.1
        assert f.world.at(0.0).rectangle_distances(link_rectangles(f.q0, ROBOT)).min() >= 0.03
        b = f.bounds
        assert np.all((f.path >= b[:2]) & (f.path <= b[2:]))


def test_features_vary_over_seeds(fields):
    obstacles = [o for doc in fields.values() for o in doc["obstacles"]]
    labels = " ".join(o["label"] for o in obstacles)
    for what in ("pole", "thin wall", "low box", "moving box", "box", "crate", "cylinder"):
        assert what in labels
    thin = [o for o in obstacles if o["label"].startswith("thin wall")]
    assert all(o["thickness"] == 0.005 for o in thin)
    low = [o for o in obstacles if o["label"].startswith("low box")]
    assert all(ROBOT.range_sensor.height < o["height"] < ROBOT.laser.height for o in low)
    assert {o["surface"] for o in obstacles} == {"matte", "dark", "glass"}
    ends = [(d["generator"]["drawn"]["open_back"], d["generator"]["drawn"]["open_end"])
            for d in fields.values()]
    assert any(e for _, e in ends) and not all(e for _, e in ends)
    widths = [w for d in fields.values() for w in d["generator"]["drawn"].get("widths", [])]
    assert max(widths) - min(widths) > 0.3
    moving = [o for (k, _), d in fields.items() if k == "moving" for o in d["obstacles"] if "motion" in o]
    assert moving and all(o["motion"]["loop"] for o in moving)


def test_a_moving_box_comes_close_to_the_path_but_leaves_the_head_room(fields):
    f = field_from_dict(fields[("moving", 0)])
    movers = [i for i, o in enumerate(f.world.obstacles) if o.motion is not None]
    s = np.linspace(0, 1, 40)[:, None]
    pts = np.vstack([a + s * (b - a) for a, b in zip(f.path[:-1], f.path[1:], strict=True)])
    d = [f.world.at(t).point_distances(pts)[:, movers].min() for t in np.linspace(0, 120, 121)]
    assert min(d) < 0.3 < max(d)  # it slides in toward the path and back out


def test_narrow_passage_gets_a_smaller_start_wave_and_overrides_are_recorded():
    doc = generate("pipe", 0, overrides={"width": [0.25, 0.26]})
    assert doc["generator"]["params"]["width"] == [0.25, 0.26]
    assert max(abs(p) for p in doc["robot"]["phi"]) < 0.35


def test_parameters_errors_name_the_key():
    with pytest.raises(GeneratorError, match="'colour'"):
        generate("corridor", 0, overrides={"colour": 1})
    with pytest.raises(GeneratorError, match="'poles'"):
        generate("corridor", 0, overrides={"poles": [1.5, 2]})
    with pytest.raises(GeneratorError, match="'open_end'"):
        generate("corridor", 0, overrides={"open_end": 2})
    with pytest.raises(GeneratorError, match="'kind'"):
        generate("maze", 0)
    with pytest.raises(GeneratorError, match="singular|passable"):
        generate("pipe", 0, overrides={"width": 0.1})


def test_a_blocked_passage_has_no_head_path():
    f = load_field("A")
    wall = geo.segment([1.4, 0.3], [2.3, 0.3], 0.05, label="blocker")
    world = geo.World(f.world.obstacles + [wall])
    assert head_path(f.world, f.bounds, f.head[:2], f.goal_center, 0.08) is not None
    assert head_path(world, f.bounds, f.head[:2], f.goal_center, 0.08) is None


def test_surface_is_validated_and_defaults_to_matte():
    doc = copy.deepcopy(load_field("A").raw)
    assert all(o.surface == "matte" for o in field_from_dict(doc).world.obstacles)
    doc["obstacles"][6]["surface"] = "glass"
    assert field_from_dict(doc).world.obstacles[6].surface == "glass"
    doc["obstacles"][6]["surface"] = "shiny"
    with pytest.raises(FieldError, match=r"obstacles\[6\] 'box B'\.surface"):
        field_from_dict(doc)
    doc["obstacles"][6]["surface"] = "matte"
    doc["generator"] = "corridor"
    with pytest.raises(FieldError, match="'generator'"):
        field_from_dict(doc)


@pytest.mark.parametrize("seed", [109, 110, 112])
def test_a_crate_that_would_cross_itself_is_drawn_again(seed):
    """Rubble seeds 109, 110 and 112 first drew a crate whose closing edge cut another edge
    (the loader refuses it): the crate is drawn again from the same generator, so the seed
    gives one loadable field, the same bytes every time."""
    doc = generate("rubble", seed)
    crates = [np.array(o["points"]) for o in doc["obstacles"] if o["label"].startswith("crate")]
    assert crates
    assert not any(self_intersecting(p) for p in crates)
    assert dumps(generate("rubble", seed)) == dumps(doc)
    field_from_dict(doc)
