"""Formation specification: thesis listing, extended format, validation, templates, CLI."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest

from supervisor.cli.main import main
from supervisor.errors import ConfigError, FormationError
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.spec import (
    VIRTUAL,
    FormationSpec,
    FormationSpecError,
    load_formation,
    parse_formation,
)
from supervisor.formation.templates import (
    KINDS,
    formation_document,
    make_formation,
    shipped_formations,
)

DATA = Path(__file__).parent / "data" / "formations"
BROKEN = DATA / "thesis_listing_a1_broken.json"
PAGE1 = DATA / "thesis_listing_a1_page1.json"
FIXED = DATA / "thesis_listing_a1_fixed.json"
R45 = math.sqrt(0.5)


def base_doc() -> dict[str, Any]:
    """A valid three-ship V in the thesis format (metres)."""
    return {
        "name": "V",
        "has_leader": True,
        "drones": [
            {"name": "1", "role": "Camera", "personal_space": 10, "emergency_space": 10,
             "is_leader": True},
            {"name": "2", "role": "Infrared", "personal_space": 10, "emergency_space": 5,
             "is_leader": False},
            {"name": "3", "role": "Infrared", "personal_space": 10, "emergency_space": 5,
             "is_leader": False},
        ],
        "geometry": [
            {"drone_name": "2", "relative_to": "1", "distance": [0, 4, 300]},
            {"drone_name": "3", "relative_to": "1", "distance": [0, -4, 300]},
        ],
    }


def problems_of(doc: dict[str, Any] | str) -> list[str]:
    text = doc if isinstance(doc, str) else json.dumps(doc)
    with pytest.raises(FormationSpecError) as info:
        parse_formation(text, "f.json")
    assert str(info.value) == "\n".join(info.value.problems)
    return info.value.problems


def one_problem(doc: dict[str, Any]) -> str:
    probs = problems_of(doc)
    assert len(probs) == 1, probs
    return probs[0]


# ---------------------------------------------------------------------------------------------
# The thesis's own listing


def test_broken_thesis_listing_names_file_line_and_column() -> None:
    with pytest.raises(FormationError) as info:
        load_formation(BROKEN)
    msg = str(info.value)
    # line 38 '"steering_factor"' lacks its comma; the parser trips on line 39, column 13.
    assert msg.startswith(f"{BROKEN}:39:13: invalid JSON: Expecting ',' delimiter")
    assert "missing comma" in msg
    assert "\n" not in msg and "Traceback" not in msg
    assert isinstance(info.value.__cause__, json.JSONDecodeError)
    assert isinstance(info.value, ValueError) and isinstance(info.value, ConfigError)


def test_page_one_of_the_listing_has_a_trailing_comma() -> None:
    with pytest.raises(FormationError, match=r"page1\.json:36:9: .*trailing comma before '\}'"):
        load_formation(PAGE1)


def test_trailing_comma_in_a_list_is_explained() -> None:
    probs = problems_of('{"name": "x",\n "drones": [1,\n]}')
    assert probs == ["f.json:3:1: invalid JSON: Expecting value (trailing comma before ']')"]


def test_corrected_thesis_listing_loads_with_thesis_semantics() -> None:
    spec = load_formation(FIXED)
    assert spec.name == "V_Formation" and spec.has_leader and spec.units == "m"
    lead = spec.leader()
    assert lead is not None and lead.name == "1" and lead.role == "Camera"
    assert [d.aircraft_id for d in spec.drones] == [0, 1, 2]  # default: list position
    assert [d.name for d in spec.followers()] == ["2", "3"]
    assert spec.succession == ("1", "2", "3")
    right, left = spec.slot_geometry("2"), spec.slot_geometry("3")
    assert isinstance(right, SlotGeometry)
    assert (right.along, right.cross, right.up) == pytest.approx((-300 * R45, 300 * R45, 0.0))
    assert (left.along, left.cross) == pytest.approx((-300 * R45, -300 * R45))
    assert right.horizontal_distance == pytest.approx(300.0)
    assert (right.distance_min, right.distance_max) == pytest.approx((300.0, 500.0))
    assert (right.steering_factor, right.desired_distance) == (4.0, 300.0)
    assert left.steering_factor == -4.0


def test_shipped_thesis_v_is_in_feet() -> None:
    spec = load_formation(shipped_formations()["thesis_v"])
    assert spec.units == "ft"
    g = spec.slot_geometry("2")
    assert g.horizontal_distance == pytest.approx(300 * 0.3048)
    assert (g.distance_min, g.distance_max) == pytest.approx((91.44, 152.4))
    assert spec.drone("1").emergency_space == pytest.approx(3.048)
    assert g.steering_factor == 4.0  # not a length: not converted


def test_line_astern_from_a_zero_steering_factor() -> None:
    doc = base_doc()
    doc["geometry"][0]["distance"] = [-12, 0, 100]
    doc["geometry"][1] = {"drone_name": "3", "relative_to": "2", "distance": [12, 0, 100]}
    spec = parse_formation(json.dumps(doc))
    g2, g3 = spec.slot_geometry("2"), spec.slot_geometry("3")
    assert (g2.along, g2.cross, g2.up) == (-100.0, 0.0, -12.0)
    assert (g3.along, g3.cross, g3.up) == (-200.0, 0.0, 0.0)
    assert g3.steering_factor == 0.0


# ---------------------------------------------------------------------------------------------
# Extended format


def test_explicit_offset_wins_over_the_triple() -> None:
    doc = base_doc()
    doc["geometry"][0]["offset"] = {"along": -20, "cross": 15, "up": 3}
    doc["geometry"][0]["distance_range"] = [20, 30]
    spec = parse_formation(json.dumps(doc))
    g = spec.slot_geometry("2")
    assert (g.along, g.cross, g.up) == (-20.0, 15.0, 3.0)
    assert (g.distance_min, g.distance_max) == (20.0, 30.0)
    assert (g.steering_factor, g.desired_distance) == (4.0, 300.0)  # thesis parameters kept
    assert spec.slots["2"].explicit_offset and not spec.slots["3"].explicit_offset


def test_offset_only_slot_gets_default_range_and_side() -> None:
    doc = base_doc()
    doc["geometry"][0] = {"drone_name": "2", "relative_to": "1",
                          "offset": {"along": -30, "cross": -40}}
    g = parse_formation(json.dumps(doc)).slot_geometry("2")
    assert g.up == 0.0 and g.horizontal_distance == 50.0
    assert (g.distance_min, g.distance_max) == pytest.approx((40.0, 60.0))
    assert g.steering_factor < 0.0 and g.desired_distance == 50.0


def test_units_feet_convert_every_length() -> None:
    doc = base_doc()
    doc["units"] = "ft"
    doc["geometry"][0] = {"drone_name": "2", "relative_to": "1",
                          "offset": {"along": -100, "cross": 0, "up": -10},
                          "distance_range": [90, 110]}
    spec = parse_formation(json.dumps(doc))
    g = spec.slot_geometry("2")
    assert (g.along, g.up) == pytest.approx((-30.48, -3.048))
    assert (g.distance_min, g.distance_max) == pytest.approx((27.432, 33.528))
    assert spec.drone("2").personal_space == pytest.approx(3.048)


def test_chain_resolves_to_offsets_from_the_leader() -> None:
    doc = base_doc()
    doc["drones"].append({"name": "4", "personal_space": 10, "emergency_space": 5,
                          "is_leader": False, "id": 9})
    doc["geometry"].append({"drone_name": "4", "relative_to": "2",
                            "offset": {"along": -10, "cross": 20, "up": -5},
                            "distance_range": [20, 30]})
    spec = parse_formation(json.dumps(doc))
    g = spec.slot_geometry("4")
    assert (g.along, g.cross, g.up) == pytest.approx((-300 * R45 - 10, 300 * R45 + 20, -5.0))
    own = math.hypot(10, 20)
    assert g.distance_min == pytest.approx(g.horizontal_distance - (own - 20))
    assert g.distance_max == pytest.approx(g.horizontal_distance + (30 - own))
    assert g.desired_distance == pytest.approx(g.horizontal_distance)
    assert g.steering_factor == 4.0  # right of the leader
    assert spec.drone_by_id(9) is spec.drone("4")
    assert spec.drone_by_id(7) is None
    assert spec.position("1") == (0.0, 0.0, 0.0)
    with pytest.raises(KeyError):
        spec.slot_geometry("1")
    with pytest.raises(KeyError):
        spec.drone("nope")


def test_virtual_leader() -> None:
    doc = base_doc()
    doc["has_leader"] = False
    doc["drones"][0]["is_leader"] = False
    doc["geometry"].insert(0, {"drone_name": "1", "relative_to": VIRTUAL,
                               "offset": {"along": 0, "cross": 0, "up": 0},
                               "distance_range": [0, 10]})
    spec = parse_formation(json.dumps(doc))
    assert spec.leader() is None and spec.leader_name == VIRTUAL
    assert len(spec.followers()) == 3
    assert spec.slot_geometry("1").horizontal_distance == 0.0
    # relative_to "virtual" is refused when the formation has a real leader
    doc2 = base_doc()
    doc2["geometry"][0]["relative_to"] = VIRTUAL
    assert "only for formations with" in one_problem(doc2)


def test_explicit_succession() -> None:
    doc = base_doc()
    doc["succession"] = ["1", "3", "2"]
    assert parse_formation(json.dumps(doc)).succession == ("1", "3", "2")


# ---------------------------------------------------------------------------------------------
# Rejections: each a clear message with the JSON path


def _mut(fn: Any) -> dict[str, Any]:
    doc = base_doc()
    fn(doc)
    return doc


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda d: d["geometry"][0].update(drone_name="7"),
         "f.json: geometry[0].drone_name: unknown drone '7'"),
        (lambda d: d["geometry"][1].update(relative_to="X"),
         "f.json: geometry[1].relative_to: unknown drone 'X'"),
        (lambda d: d["drones"][2].update(name="2"),
         "f.json: drones[2].name: duplicate drone name '2' (also drones[1])"),
        (lambda d: [d["drones"][1].update(id=4), d["drones"][2].update(id=4)],
         "f.json: drones[2].id: duplicate aircraft id 4 (also drones[1])"),
        (lambda d: d["drones"][1].update(id=16),
         "f.json: drones[1].id: must be an integer 0..15 (the CAN peer id), got 16"),
        (lambda d: d["drones"][0].update(is_leader=False),
         'f.json: drones: "has_leader" is true but no drone has "is_leader": true'),
        (lambda d: d["drones"][1].update(personal_space=-3),
         "f.json: drones[1].personal_space: must be >= 0, got -3"),
        (lambda d: d["drones"][1].update(emergency_space=12),
         "f.json: drones[1].emergency_space: emergency space (12 m) must not exceed personal "
         "space (10 m)"),
        (lambda d: d["drones"][1].update(is_leader="no"),
         "f.json: drones[1].is_leader: must be true or false, got the string 'no'"),
        (lambda d: d["drones"][1].update(personal_space=True),
         "f.json: drones[1].personal_space: must be a number, got true"),
        (lambda d: d["geometry"][0].update(distance=[0, 4, -300]),
         "f.json: geometry[0].distance[2]: must be > 0, got -300"),
        (lambda d: d["geometry"][0].update(distance=[0, 4]),
         "f.json: geometry[0].distance: must be [altitude_from_leader, steering_factor, "
         "desired_distance], got a list of 2"),
        (lambda d: d["geometry"][0].update(distance_range=[100, 200]),
         "f.json: geometry[0].distance_range: [100, 200] m does not contain the slot's own "
         "distance 300 m"),
        (lambda d: d["geometry"][0].update(distance_range=[400, 200]),
         "f.json: geometry[0].distance_range: min 400 is greater than max 200"),
        (lambda d: d["geometry"][0].update(offset={"along": -1, "cross": 1, "uup": 0}),
         'f.json: geometry[0].offset.uup: unknown key (expected "along", "cross", "up")'),
        (lambda d: d.update(colour="red"),
         'f.json: colour: unknown key (expected "name", "has_leader", "drones", "geometry", '
         '"units", "succession", "description")'),
        (lambda d: d.pop("has_leader"), 'f.json: (top level): missing key "has_leader"'),
        (lambda d: d.update(units="furlong"),
         "f.json: units: must be one of 'm', 'ft', got 'furlong'"),
        (lambda d: d["geometry"].pop(), "f.json: drones[2]: follower '3' has no slot in "
                                        '"geometry"'),
        (lambda d: d["geometry"].append({"drone_name": "1", "relative_to": "2",
                                         "offset": {"along": 0, "cross": 50}}),
         "f.json: geometry[2]: the leader '1' must not have a slot"),
        (lambda d: d["geometry"].append({"drone_name": "2", "relative_to": "1",
                                         "distance": [0, 0, 50]}),
         "f.json: geometry[2].drone_name: second slot for drone '2' (also geometry[0])"),
        (lambda d: d["geometry"][0].pop("distance"),
         'f.json: geometry[0]: needs "distance" [altitude_from_leader, steering_factor, '
         'desired_distance] or "offset" {along, cross, up}'),
        (lambda d: d["geometry"][0].update(relative_to="2"),
         "f.json: geometry[0].relative_to: drone '2' cannot be relative to itself"),
        (lambda d: d.update(succession=["1", "2", "Z"]),
         "f.json: succession[2]: unknown drone 'Z'"),
        (lambda d: d.update(succession=["2", "1"]),
         "f.json: succession[0]: must be the leader '1', got '2'"),
        (lambda d: d["drones"].append({"name": VIRTUAL, "personal_space": 1,
                                       "emergency_space": 1, "is_leader": False}),
         'f.json: drones[3].name: "virtual" is reserved for the virtual leader'),
    ],
)
def test_rejections(mutate: Any, expected: str) -> None:
    assert expected in problems_of(_mut(mutate))


def test_non_finite_numbers_are_rejected() -> None:
    text = json.dumps(base_doc()).replace('"personal_space": 10, "emergency_space": 5',
                                          '"personal_space": NaN, "emergency_space": 5', 1)
    assert problems_of(text) == ["f.json: drones[1].personal_space: must be finite, got nan"]
    text = json.dumps(base_doc()).replace("[0, -4, 300]", "[Infinity, -4, 300]")
    assert problems_of(text) == ["f.json: geometry[1].distance[0]: must be finite, got inf"]


def test_two_leaders() -> None:
    doc = base_doc()
    doc["drones"][1]["is_leader"] = True
    probs = problems_of(doc)
    assert "f.json: drones: more than one leader: '1' (drones[0]), '2' (drones[1])" in probs


def test_leader_in_a_virtual_formation_is_rejected() -> None:
    doc = base_doc()
    doc["has_leader"] = False
    assert any("drones[0].is_leader: \"has_leader\" is false (virtual leader)" in p
               for p in problems_of(doc))


def test_cycle_is_reported_once_with_its_members() -> None:
    doc = base_doc()
    doc["drones"].append({"name": "4", "personal_space": 10, "emergency_space": 5,
                          "is_leader": False})
    doc["geometry"][0]["relative_to"] = "3"
    doc["geometry"][1]["relative_to"] = "4"
    doc["geometry"].append({"drone_name": "4", "relative_to": "2", "distance": [0, 0, 50]})
    probs = problems_of(doc)
    cycles = [p for p in probs if "cycle" in p]
    assert cycles == ["f.json: geometry[0].relative_to: cycle in relative_to: "
                      "'2' -> '3' -> '4' -> '2'"]


def test_slot_inside_another_drones_emergency_space() -> None:
    doc = base_doc()
    doc["geometry"][0] = {"drone_name": "2", "relative_to": "1",
                          "offset": {"along": -6, "cross": 0, "up": 0}}
    p = one_problem(doc)
    assert p == ("f.json: geometry[0]: slot of '2' is 6.00 m from '1', inside the emergency "
                 "space (10 m) of '1'")
    # two followers on top of each other (a chain of zero length is not needed: same offsets)
    doc = base_doc()
    doc["geometry"][1]["distance"] = [3, 4, 300]
    p = one_problem(doc)
    assert "slot of '3' is 3.00 m from '2', inside the emergency space (5 m) of '2'" in p


def test_duplicate_json_keys_are_reported() -> None:
    text = json.dumps(base_doc()).replace('"name": "V",', '"name": "V", "name": "W",')
    assert problems_of(text) == ["f.json: name: key given more than once"]


def test_all_problems_are_collected_one_per_line() -> None:
    doc = base_doc()
    doc["drones"][1]["personal_space"] = -1
    doc["geometry"][1]["relative_to"] = "Q"
    doc["units"] = "yd"
    probs = problems_of(doc)
    assert len(probs) == 3
    assert all(p.startswith("f.json: ") for p in probs)


@pytest.mark.parametrize("text", ["", "[]", "null", "42", '"V"'])
def test_not_an_object(text: str) -> None:
    probs = problems_of(text)
    assert len(probs) == 1 and probs[0].startswith("f.json")


def test_unreadable_and_non_utf8_files(tmp_path: Path) -> None:
    with pytest.raises(FormationError, match=r"missing\.json: cannot read"):
        load_formation(tmp_path / "missing.json")
    bad = tmp_path / "latin1.json"
    bad.write_bytes(b'{\n  "name": "caf\xe9"\n}')
    with pytest.raises(FormationError, match=r"latin1\.json:2:15: not UTF-8"):
        load_formation(bad)


# ---------------------------------------------------------------------------------------------
# Round trip and leader succession


def test_to_json_round_trip() -> None:
    for spec in (load_formation(FIXED), make_formation("v", 5, 40.0, altitude_step=-2.0)):
        again = parse_formation(spec.to_json(), "again")
        assert again == spec
        for f in spec.followers():
            assert again.slot_geometry(f.name) == spec.slot_geometry(f.name)


def test_to_json_of_feet_file_is_metres() -> None:
    spec = load_formation(shipped_formations()["thesis_v"])
    again = parse_formation(spec.to_json())
    assert again.units == "m"
    assert again.slot_geometry("2") == spec.slot_geometry("2")


def _absolute(spec: FormationSpec) -> dict[str, tuple[float, float, float]]:
    return {d.name: spec.position(d.name) for d in spec.drones}


def test_with_leader_drops_the_old_leader_and_keeps_positions() -> None:
    spec = make_formation("v", 5, 40.0, altitude_step=-3.0)
    before = _absolute(spec)
    new = spec.with_leader("2")
    assert new.leader_name == "2" and [d.name for d in new.drones] == ["2", "3", "4", "5"]
    assert new.succession == ("2", "3", "4", "5")
    o = before["2"]
    for name, p in _absolute(new).items():
        assert p == pytest.approx((before[name][0] - o[0], before[name][1] - o[1],
                                   before[name][2] - o[2]))
    # "4" was chained on "2" and keeps its slot; "3" was on the old leader and is re-anchored
    assert new.slots["4"].relative_to == "2" and new.slots["4"] == spec.slots["4"]
    assert new.slots["3"].relative_to == "2"
    g3 = new.slot_geometry("3")
    assert g3.steering_factor < 0.0  # still on the left of the (new) leader
    assert g3.distance_min <= g3.horizontal_distance <= g3.distance_max
    assert new.drone("3").aircraft_id == spec.drone("3").aircraft_id


def test_with_leader_can_keep_the_old_leader() -> None:
    spec = make_formation("line_astern", 4, 30.0)
    new = spec.with_leader("3", keep_old_leader=True)
    assert new.leader_name == "3" and len(new.drones) == 4
    assert new.position("1") == pytest.approx((60.0, 0.0, 0.0))
    assert new.position("2") == pytest.approx((30.0, 0.0, 0.0))  # chained on "1"
    assert new.position("4") == pytest.approx((-30.0, 0.0, 0.0))
    assert new.succession[0] == "3" and set(new.succession) == {"1", "2", "3", "4"}


def test_with_leader_from_a_virtual_leader() -> None:
    doc = base_doc()
    doc["has_leader"] = False
    doc["drones"][0]["is_leader"] = False
    doc["geometry"].insert(0, {"drone_name": "1", "relative_to": VIRTUAL,
                               "offset": {"along": 10, "cross": 0}})
    new = parse_formation(json.dumps(doc)).with_leader("1")
    assert new.has_leader and new.leader_name == "1"
    assert new.position("2") == pytest.approx((-300 * R45, 300 * R45, 0.0))


def test_with_leader_of_the_leader_is_identity() -> None:
    spec = make_formation("box", 4, 30.0)
    assert spec.with_leader("1") is spec
    with pytest.raises(KeyError):
        spec.with_leader("9")


# ---------------------------------------------------------------------------------------------
# Templates


COUNTS = {"box": (4, 6, 8), "finger_right": (3, 4, 5, 7), "finger_left": (3, 4, 5, 7)}


@pytest.mark.parametrize("kind", KINDS)
def test_templates_are_valid_for_many_counts(kind: str) -> None:
    for count in COUNTS.get(kind, (2, 3, 4, 5, 8)):
        spec = make_formation(kind, count, 30.0, altitude_step=-2.0)
        assert len(spec.drones) == count and spec.leader_name == "1"
        pos = _absolute(spec)
        assert pos["1"] == (0.0, 0.0, 0.0)
        names = list(pos)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                # sensible spacing: nobody is within half a spacing of anyone else
                assert math.dist(pos[a], pos[b]) > 15.0, (kind, count, a, b)
        for f in spec.followers():
            g = spec.slot_geometry(f.name)
            # everyone behind the leader (a line abreast: abeam of it)
            assert g.along < 0.0 or (kind == "line_abreast" and g.along == 0.0)
            assert g.distance_min <= g.horizontal_distance <= g.distance_max
        again = parse_formation(spec.to_json())
        assert again == spec


def test_template_shapes() -> None:
    s = 50.0
    v = make_formation("v", 5, s)
    assert v.position("2")[1] > 0 > v.position("3")[1]
    assert v.slots["4"].relative_to == "2" and v.slots["5"].relative_to == "3"
    la = make_formation("line_astern", 3, s, altitude_step=-5)
    assert la.position("3") == pytest.approx((-2 * s, 0.0, -10.0))
    assert la.slots["3"].relative_to == "2"  # a chain
    er = make_formation("echelon_right", 4, s)
    assert all(er.position(n)[1] > 0 for n in "234")
    assert er.position("4") == pytest.approx((-3 * s * R45, 3 * s * R45, 0.0))
    el = make_formation("echelon_left", 4, s)
    assert all(el.position(n)[1] < 0 for n in "234")
    box = make_formation("box", 4, s)
    assert box.position("3") == pytest.approx((-s, 0.0, 0.0))
    assert box.position("4") == pytest.approx((-s - s * R45, s * R45, 0.0))
    fr = make_formation("finger_right", 4, s)
    # wingman left, element lead right, its wingman further right
    assert fr.position("2")[1] < 0 < fr.position("3")[1] < fr.position("4")[1]
    fl = make_formation("finger_left", 4, s)
    assert fl.position("2")[1] > 0 > fl.position("3")[1] > fl.position("4")[1]


@pytest.mark.parametrize(
    ("kind", "count", "spacing", "match"),
    [
        ("box", 3, 30.0, "box needs an even number of aircraft >= 4"),
        ("box", 5, 30.0, "box needs an even number"),
        ("finger_right", 2, 30.0, "finger needs at least 3 aircraft"),
        ("diamond", 4, 30.0, "unknown formation kind 'diamond'"),
        ("v", 1, 30.0, "count must be an integer >= 2"),
        ("v", 17, 30.0, "count must be at most 16"),
        ("v", 3, 0.0, "spacing must be a finite number > 0"),
        ("v", 3, math.nan, "spacing must be a finite number"),
        ("v", 3, 3.0, "inside the emergency space"),
    ],
)
def test_template_rejections(kind: str, count: int, spacing: float, match: str) -> None:
    with pytest.raises(FormationError, match=match):
        make_formation(kind, count, spacing)


def test_shipped_examples_are_valid_and_match_their_templates() -> None:
    shipped = shipped_formations()
    expected = {"line_astern_3", "v_3", "box_4", "finger_right_4", "finger_left_4",
                "echelon_right_4", "echelon_left_4", "thesis_v"}
    assert expected <= set(shipped)
    for stem, path in shipped.items():
        spec = load_formation(path)
        if stem == "thesis_v":
            continue
        kind, count = stem.rsplit("_", 1)
        assert json.loads(path.read_text()) == formation_document(kind, int(count), 50.0)
        assert spec == make_formation(kind, int(count), 50.0)


def test_template_document_is_not_shared_state() -> None:
    a = formation_document("v", 3, 30.0)
    b = copy.deepcopy(a)
    a["drones"][0]["name"] = "zzz"
    assert formation_document("v", 3, 30.0) == b


# ---------------------------------------------------------------------------------------------
# CLI


def test_cli_check_ok_and_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["formation", "check", str(FIXED)]) == 0
    assert capsys.readouterr().out == f"{FIXED}: ok (V_Formation, 3 drones)\n"
    assert main(["formation", "check", str(FIXED), str(BROKEN)]) == 2
    out = capsys.readouterr().out.splitlines()
    assert out[0].endswith("ok (V_Formation, 3 drones)")
    assert out[1].startswith(f"{BROKEN}:39:13: invalid JSON")


def test_cli_check_prints_one_line_per_problem(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    doc = base_doc()
    doc["drones"][1]["personal_space"] = -1
    doc["geometry"][1]["relative_to"] = "Q"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main(["formation", "check", str(bad)]) == 2
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and all(line.startswith(f"{bad}: ") for line in lines)
    assert any("drones[1].personal_space" in line for line in lines)
    assert any("geometry[1].relative_to: unknown drone 'Q'" in line for line in lines)


def test_cli_show_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["formation", "show", str(FIXED)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "V_Formation: 3 drones, leader 1, succession 1 > 2 > 3"
    assert out[1].split()[:5] == ["drone", "id", "role", "leader", "relative_to"]
    row2 = out[3].split()
    assert row2[:5] == ["2", "1", "Infrared", "no", "1"]
    assert row2[5:10] == ["-212.1", "212.1", "0.0", "300.0", "300.0..500.0"]
    assert main(["formation", "show", str(FIXED), "--units", "ft"]) == 0
    assert "984.3" in capsys.readouterr().out  # 300 m in feet


def test_cli_show_bad_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["formation", "show", str(PAGE1)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{PAGE1}:36:9:") and "Traceback" not in err


def test_cli_template(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "f4.json"
    assert main(["formation", "template", "finger_right", "--count", "4", "--spacing", "40",
                 "-o", str(out)]) == 0
    assert "wrote finger_right_4 (4 drones)" in capsys.readouterr().out
    assert load_formation(out) == make_formation("finger_right", 4, 40.0)
    assert main(["formation", "template", "v", "-n", "3", "-s", "40"]) == 0
    assert parse_formation(capsys.readouterr().out) == make_formation("v", 3, 40.0)
    assert main(["formation", "template", "box", "-n", "3", "-s", "40"]) == 2
    assert "box needs an even number" in capsys.readouterr().err
    assert main(["formation", "template", "v", "-n", "3", "-s", "2"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and all("inside the emergency space" in line for line in err)


def test_cli_help_mentions_the_format(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["formation", "--help"])
    assert info.value.code == 0
    assert "docs/formation-format.md" in capsys.readouterr().out
