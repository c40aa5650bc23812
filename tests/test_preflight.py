"""Pre-flight parameter rules: what a sortie needs, one problem line per parameter in the way."""

from __future__ import annotations

import pytest

from chaosmission.mission.preflight import SortieNeeds, check, checked_parameters, requirements
from chaosmission.planning.flight_model import FIRMWARE_PARAMETERS


def needs(firmware: str = "px4", **changes: object) -> SortieNeeds:
    base = {"firmware": firmware, "speed_m_s": 8.0, "altitude_m": 40.0, "farthest_m": 238.0,
            "first_waypoint_m": 26.0, "tracking_allowance_m": 3.0}
    return SortieNeeds(**{**base, **changes})


def defaults(firmware: str, **changes: float) -> dict[str, float]:
    values = {name: entry.default for name, entry in FIRMWARE_PARAMETERS[firmware].items()}
    return {**values, **changes}


def test_px4_defaults_fly_the_sortie_as_planned() -> None:
    assert check(needs(), defaults("px4")) == []


def test_ardupilot_defaults_leave_the_geofence_unenforced_and_the_fix_is_named() -> None:
    (problem,) = check(needs("ardupilot", tracking_allowance_m=2.0), defaults("ardupilot"))
    assert problem.line() == ("parameter FENCE_ENABLE is 0; needs 1: the uploaded geofence is "
                              "not enforced otherwise")
    assert problem.fix == 1.0


def test_enabling_the_ardupilot_fence_brings_its_circle_and_ceiling_into_force() -> None:
    values = defaults("ardupilot", FENCE_ENABLE=1, FENCE_RADIUS=150, FENCE_ALT_MAX=35)
    problems = {p.name: p for p in check(needs("ardupilot", tracking_allowance_m=2.0), values)}
    assert set(problems) == {"FENCE_RADIUS", "FENCE_ALT_MAX"}
    radius = problems["FENCE_RADIUS"]
    assert radius.fix >= 238 + 2 + 2  # farthest + allowance + FENCE_MARGIN
    assert "circle fence would abort it into RTL" in radius.line()
    fixed = {**values, **{name: p.fix for name, p in problems.items()}}
    assert check(needs("ardupilot", tracking_allowance_m=2.0), fixed) == []
    assert check(needs("ardupilot", tracking_allowance_m=2.0),
                 defaults("ardupilot", FENCE_ENABLE=1, FENCE_TYPE=4, FENCE_RADIUS=150)) == []
    high_rtl = defaults("ardupilot", FENCE_ENABLE=1, FENCE_RADIUS=300, RTL_ALT=12000)
    (rtl,) = check(needs("ardupilot", tracking_allowance_m=2.0), high_rtl)
    assert rtl.name == "RTL_ALT" and rtl.needed == "<= 9800 cm" and rtl.fix == 4000


@pytest.mark.parametrize(
    ("values", "sortie", "line"),
    [
        ({"NAV_ACC_RAD": 10.0}, {}, "parameter NAV_ACC_RAD is 10; needs <= 3 m: the vehicle "
         "turns for the next waypoint this far before a corner"),
        ({"MIS_DIST_1WP": 100.0}, {"first_waypoint_m": 292.0}, "parameter MIS_DIST_1WP is "
         "100; needs >= 292 m (or 0, off): the first waypoint is 292 m from home"),
        ({"MPC_XY_VEL_MAX": 6.0}, {}, "parameter MPC_XY_VEL_MAX is 6; needs >= 8 m/s: PX4 caps "
         "the planned 8 m/s at it"),
        ({"GF_MAX_HOR_DIST": 200.0}, {}, "parameter GF_MAX_HOR_DIST is 200; needs >= 241 m "
         "(or 0, off)"),
        ({"GF_MAX_VER_DIST": 35.0}, {}, "parameter GF_MAX_VER_DIST is 35; needs >= 40 m"),
        ({"GF_MAX_VER_DIST": 50.0, "RTL_RETURN_ALT": 60.0}, {},
         "parameter RTL_RETURN_ALT is 60; needs <= 50 m: an RTL climbs to it first"),
        ({"GF_ACTION": 0.0}, {}, "parameter GF_ACTION is 0; needs not 0"),
        ({"GF_PREDICT": 1.0}, {}, "parameter GF_PREDICT is 1; needs 0"),
    ],
)  # fmt: skip
def test_each_px4_rule_names_parameter_value_need_and_why(values, sortie, line) -> None:
    found = [p.line() for p in check(needs(**sortie), defaults("px4", **values))]
    assert any(text.startswith(line) for text in found), found


def test_off_values_and_missing_parameters_are_no_problem() -> None:
    assert check(needs(first_waypoint_m=5000.0), defaults("px4", MIS_DIST_1WP=0.0)) == []
    assert check(needs(), {"NAV_ACC_RAD": 2.0}) == []  # a parameter the vehicle lacks


def test_requirements_list_what_a_plan_relies_on_and_every_name_is_read() -> None:
    for firmware in ("px4", "ardupilot"):
        names = {r.name for r in requirements(needs(firmware))}
        assert names <= set(checked_parameters(firmware))
    px4 = {r.name: r.needed for r in requirements(needs())}
    assert px4["NAV_ACC_RAD"] == "<= 3 m"
    assert px4["MIS_DIST_1WP"] == ">= 26 m (or 0, off)"
