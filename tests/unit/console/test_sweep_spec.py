"""Sweep specs: the issue's format, the cross product, key routing, errors naming the key,
and run ids that follow the full configuration."""

import tomllib

import pytest

from console.sweep.report import wilson
from console.sweep.spec import SpecError, load_spec, parse_spec, runs

ISSUE_SPEC = """
fields = ["A", "B"]        # shipped names, field files, or {generate = {kind = "corridor", seeds = [0, 1, 2]}}
cases = [1, 3]
seeds = [0]
duration = 60              # simulated seconds per run
[vary]                     # the cross product of these keys, on top of fields × cases × seeds
a_o = [10.0, 30.0]
"""


def test_the_issue_spec_is_the_cross_product(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(ISSUE_SPEC)
    configs = runs(load_spec(p))
    assert len(configs) == 2 * 2 * 1 * 2
    cols = {(c["columns"]["field"], c["columns"]["case"], c["columns"]["a_o"]) for c in configs}
    assert len(cols) == 8
    assert all(c["duration"] == 60.0 and c["pose"] == "slam" for c in configs)
    assert {c["controller"]["a_o"] for c in configs} == {10.0, 30.0}
    assert len({c["id"] for c in configs}) == 8


def _spec(text: str):
    return parse_spec(tomllib.loads(text))


def test_robot_controller_and_run_keys_reach_the_run():
    configs = runs(_spec('fields = ["A"]\n[set]\n"laser.rate" = 20.0\n[vary]\n'
                         '"range_sensor.sigma" = [0.001, 0.02]\nmode_set = ["reduced", "full"]\n'
                         'duration = [5, 10]\n"laser.fov_deg" = [180.0]\n'))
    assert len(configs) == 8
    assert {c["robot"]["range_sensor"]["sigma"] for c in configs} == {0.001, 0.02}
    assert {c["robot"]["laser"]["rate"] for c in configs} == {20.0}
    assert {round(c["robot"]["laser"]["fov"], 6) for c in configs} == {3.141593}
    assert {c["controller"]["mode_set"] for c in configs} == {"reduced", "full"}
    assert {c["duration"] for c in configs} == {5.0, 10.0}
    assert set(configs[0]["columns"]) >= {"range_sensor.sigma", "mode_set", "duration",
                                          "laser.fov_deg"}


def test_listed_points_are_crossed_with_vary():
    configs = runs(_spec('fields = ["A"]\n[[points]]\nd0 = 0.2\n[[points]]\nd0 = 0.4\ndT = 0.5\n'
                         '[vary]\na_o = [10.0, 30.0]\n'))
    got = sorted((c["controller"]["d0"], c["controller"]["dT"], c["controller"]["a_o"])
                 for c in configs)
    assert got == [(0.2, 1.0, 10.0), (0.2, 1.0, 30.0), (0.4, 0.5, 10.0), (0.4, 0.5, 30.0)]


@pytest.mark.parametrize("text, key", [
    ('fields = ["A"]\ncolour = 1', "'colour'"),
    ('fields = ["A"]\n[vary]\na_oo = [1.0]', "vary.a_oo"),
    ('fields = ["A"]\n[vary]\n"laser.colour" = [1.0]', "vary.laser.colour"),
    ('fields = ["A"]\n[set]\nspeeed = 1.0', "set.speeed"),
    ('fields = ["A"]\n[[points]]\nfoo = 1', "points[0].foo"),
    ('fields = [{generate = {kind = "corridor", seeds = [0], colour = 1}}]', "'colour'"),
    ('fields = ["Z"]', "fields[0]"),
    ('cases = [1]', "'fields'"),
    ('fields = ["A"]\ncases = [4]', "cases[0]"),
    ('fields = ["A"]\nposes = ["gps"]', "poses[0]"),
    ('fields = ["A"]\n[vary]\na_o = [-1.0]', "'a_o'"),
    ('fields = ["A"]\n[vary]\n"range_sensor.sigma" = [-1.0]', "range_sensor.sigma"),
    ('fields = ["A"]\n[vary]\na_o = []', "vary.a_o"),
    ('fields = ["A"]\ncases = [1]\n[vary]\ncase = [1, 2]', "vary.case"),
    ('fields = ["A"]\ndrive = "fly"', "'drive'"),
    ('fields = ["A"]\ndrive = 1', "'drive'"),
    ('fields = ["A"]\n[set]\ndrive = "teleop"', "set.drive"),
    ('fields = ["A"]\n[vary]\ndrive = ["goal", "Goal"]', "vary.drive[1]"),
    ('fields = ["A"]\n[[points]]\n[[points]]\ndrive = "autopilot "', "points[1].drive"),
    ('fields = ["A"]\n[vary]\n"navigation.colour" = [1.0]', "vary.navigation.colour"),
    ('fields = ["A"]\n[vary]\n"navigation.check_margin" = [-1.0]', "navigation.check_margin"),
    ('fields = ["A"]\n[set]\n"navigation.speed" = 0.02', "run key 'speed'"),
])
def test_errors_name_the_key(text, key):
    with pytest.raises(SpecError) as exc:
        _spec(text)
    assert key in str(exc.value)


def test_drive_is_a_run_key_that_reaches_the_run():
    from console.sweep.runner import drive_arguments
    from console.sweep.spec import DRIVES

    configs = runs(_spec('fields = ["A"]\n[vary]\ndrive = ["autopilot", "checked", "goal", '
                         '"explore"]\n'))
    assert sorted(c["drive"] for c in configs) == sorted(DRIVES)
    assert {c["columns"]["drive"] for c in configs} == set(DRIVES)  # a result column
    assert len({c["id"] for c in configs}) == 4  # the drive is part of what a run is
    assert runs(_spec('fields = ["A"]'))[0]["drive"] == "autopilot"  # the paper's operator
    assert runs(_spec('fields = ["A"]\ndrive = "goal"'))[0]["drive"] == "goal"
    # what each drive asks of simulate(): exactly one way to move the head
    assert drive_arguments("autopilot") == {"goal": None, "explore": False, "head_check": False}
    assert drive_arguments("checked") == {"goal": None, "explore": False, "head_check": True}
    assert drive_arguments("goal") == {"goal": "field", "explore": False, "head_check": False}
    assert drive_arguments("explore") == {"goal": None, "explore": True, "head_check": False}


def test_generated_fields_and_files(tmp_path):
    from controller.world.generate import dumps, generate

    (tmp_path / "mine.json").write_text(dumps(generate("pipe", 4)))
    spec = _spec('fields = ["mine.json", {generate = {kind = "zigzag", seed = 2, count = 2}}]'
                 .replace("mine.json", str(tmp_path / "mine.json")))
    assert list(spec.fields) == ["pipe-4", "zigzag-2", "zigzag-3"]
    assert set(spec.generated) == {"zigzag-2", "zigzag-3"}


def test_run_id_follows_the_full_configuration():
    a = runs(_spec('fields = ["A"]\nduration = 5'))[0]
    assert a["id"] == runs(_spec('fields = ["A"]\nduration = 5'))[0]["id"]
    assert a["id"] != runs(_spec('fields = ["A"]\nduration = 6'))[0]["id"]
    assert a["id"] != runs(_spec('fields = ["A"]\nduration = 5\n[set]\nbody_width = 0.11'))[0]["id"]
    assert a["id"] != runs(_spec('fields = ["B"]\nduration = 5'))[0]["id"]


def test_wilson_interval():
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-3)  # textbook value
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-3) and hi == pytest.approx(0.7634, abs=1e-3)
    assert wilson(0, 0) == (0.0, 1.0)


def test_navigation_keys_reach_the_run(tmp_path):
    from controller.navigation.params import NavParams

    cfg = tmp_path / "robot.toml"
    cfg.write_text("[navigation]\ncheck_margin = 0.03\nhorizon = 3.0\n")
    configs = runs(_spec(f'fields = ["A"]\nconfig = "{cfg}"\n[set]\n"navigation.margin" = 0.03\n'
                         '[vary]\n"navigation.check_margin" = [0.025, 0.04]\n'))
    assert sorted(c["navigation"]["check_margin"] for c in configs) == [0.025, 0.04]
    assert {c["navigation"]["horizon"] for c in configs} == {3.0}  # from the config's table
    assert {c["navigation"]["margin"] for c in configs} == {0.03}
    assert {c["columns"]["navigation.check_margin"] for c in configs} == {0.025, 0.04}
    assert len({c["id"] for c in configs}) == 2
    default = runs(_spec('fields = ["A"]'))[0]
    assert default["navigation"] == NavParams().to_dict()


def test_a_runs_navigation_parameters_drive_its_autonomy():
    """The runner hands the run's own [navigation] to the autonomy: the local check runs at
    navigation.rate, so two seconds of a goal drive at 10 Hz take half the check steps of 20 Hz."""
    from console.sweep.runner import execute

    configs = runs(_spec('fields = ["A"]\ndrive = "goal"\nduration = 2\n'
                         '[vary]\n"navigation.rate" = [10.0, 20.0]\n'))
    steps = {}
    for cfg in configs:
        record = execute(cfg)
        assert "error" not in record, record.get("traceback")
        steps[cfg["navigation"]["rate"]] = sum(record["summary"]["autonomy"]["check_steps"].values())
    assert steps[20.0] > 30 and abs(steps[10.0] - steps[20.0] / 2) <= 2, steps
