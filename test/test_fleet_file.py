"""Fleet files: what a good file gives, and one line naming the field for each bad one."""

import math

import pytest

from swimmer_sim.config import ParameterError, swimmer_config
from swimmer_sim.fleet import FleetFileError, load_fleet, parse_fleet
from swimmer_sim.physics import CarreauYasuda, PowerLaw
from swimmer_sim.supervisor import CONFIG_DIR

SYNOVIAL_PAIR = {"fluid": "synovial", "swimmers": [
    {"name": "s1", "m1": 0.00390625, "drag_ratio": 0.1, "goal": 0.3},
    {"name": "s2", "drag_ratio": 0.5, "goal": -0.2}]}


def test_pair_file_gives_two_swimmers_in_one_fluid_with_their_goals():
    fleet = load_fleet(CONFIG_DIR / "fleets" / "pair.yaml")
    assert fleet.names == ("s1", "s2")
    assert fleet.goals == (0.3, -0.2)
    first, second = (s.config for s in fleet.swimmers)
    assert first.fluid == second.fluid == "synovial"
    assert (first.drag_ratio, second.drag_ratio) == (0.1, 0.5)
    assert first.m1 == second.m1 == 2.0**-8


def test_unset_fields_take_the_swimmer_defaults_and_goal_is_optional():
    fleet = parse_fleet({"fluid": "synovial", "swimmers": [{"name": "a"}]})
    assert fleet.swimmers[0].config == swimmer_config({"fluid": "synovial"})
    assert fleet.swimmers[0].goal is None


@pytest.mark.parametrize("fluid,beta,expected", [
    ({"eta0": 1.0, "eta_inf": 0.01, "lam": 2, "a": 2, "n": 0.5}, None,
     CarreauYasuda(1.0, 0.01, 2.0, 2.0, 0.5, name="carreau_yasuda")),
    ("power", 0.5, PowerLaw(0.5)),
    ({"name": "power", "beta": 2}, None, PowerLaw(2.0)),
])
def test_fluid_forms(fluid, beta, expected):
    document = {"fluid": fluid, "swimmers": [{"name": "a"}]}
    if beta is not None:
        document["beta"] = beta
    assert parse_fleet(document).swimmers[0].config.drag() == expected


def test_preset_with_an_override():
    drag = parse_fleet({"fluid": {"name": "synovial", "lam": 2.0},
                        "swimmers": [{"name": "a"}]}).swimmers[0].config.drag()
    assert float(drag.lam) == 2.0 and float(drag.eta0) == 3.4


@pytest.mark.parametrize("change,field", [
    ({"fluid": "honey"}, "fluid"),
    ({"swimmers": [{"name": "a", "m1": -1}]}, "swimmers[0].m1"),
    ({"swimmers": [{"name": "a"}, {"name": "a"}]}, "swimmers[1].name"),
    ({"swimmers": [{"name": "a", "mass": 1}]}, "swimmers[0].mass"),
    ({"swimmers": [{"name": "1a"}]}, "swimmers[0].name"),
    ({"swimmers": [{"name": "a", "goal": "x"}]}, "swimmers[0].goal"),
    ({"swimmers": [{"name": "a", "goal": math.inf}]}, "swimmers[0].goal"),
    ({"swimmers": []}, "swimmers"),
    ({"swimmers": None}, "swimmers"),
    ({"fluid": "power"}, "beta"),
    ({"beta": 0.5}, "beta"),
    ({"fluid": {"eta0": 1.0}}, "fluid.eta_inf"),
    ({"fluid": {"eta0": 1.0, "eta_inf": 2, "lam": 2, "a": 2, "n": 0.5}}, "fluid.eta_inf"),
    ({"fluid": {"name": "synovial", "n": 1.5}}, "fluid.n"),
    ({"speed": 3}, "speed"),
])
def test_bad_fields_are_named(change, field):
    document = {**SYNOVIAL_PAIR, **change}
    with pytest.raises(FleetFileError) as info:
        parse_fleet(document, source="f.yaml")
    message = str(info.value)
    assert message.startswith(f"fleet file f.yaml: {field}: ")
    assert "\n" not in message


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(FleetFileError, match="cannot read"):
        load_fleet(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("fluid: [synovial\nswimmers: {\n")
    with pytest.raises(FleetFileError, match=r"not valid YAML \(line \d+\)"):
        load_fleet(bad)


def test_custom_carreau_yasuda_as_swimmer_parameters_needs_all_five():
    with pytest.raises(ParameterError) as info:
        swimmer_config({"fluid": "carreau_yasuda", "eta0": 1.0})
    assert info.value.name == "eta_inf"
    config = swimmer_config({"fluid": "carreau_yasuda", "eta0": 1.0, "eta_inf": 0.0,
                             "lam": 3.0, "a": 2.0, "n": 0.4})
    assert config.drag() == CarreauYasuda(1.0, 0.0, 3.0, 2.0, 0.4, name="carreau_yasuda")
