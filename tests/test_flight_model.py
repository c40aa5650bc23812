"""The flight model: each firmware's own formulas where they are closed, properties elsewhere.

The model's agreement with the real autopilots is checked in SITL (tests/test_sitl.py and
bench/sitl_flights.py); here, what follows from the firmware source exactly, and what any
sane timing must satisfy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chaosmission.planning import flight_model as fm
from chaosmission.planning.flight_model import FlightModel, turn_angles

FIRMWARES = ("px4", "ardupilot")


def corner(length_in: float, length_out: float, turn_deg: float) -> np.ndarray:
    """A two-leg polyline turning ``turn_deg`` at its middle point."""
    heading = math.radians(180.0 - turn_deg)
    end = (length_in + length_out * math.cos(math.pi - heading),
           length_out * math.sin(math.pi - heading))
    return np.array([(0.0, 0.0), (length_in, 0.0), end])


def test_turn_angles_are_heading_changes_and_a_stop_is_a_reversal() -> None:
    points = np.array([(0, 0), (10, 0), (10, 10), (0, 10), (0, 10), (5, 10)], float)
    np.testing.assert_allclose(turn_angles(points), [90, 90, 180, 180])


def test_ardupilot_straight_leg_is_its_s_curve_from_rest_to_rest() -> None:
    """WPNAV defaults: 8 m/s (the mission's), 2.5 m/s2, 1 m/s3: V/A + A/J = 5.7 s on top of
    L/V for a leg long enough to reach the speed (2 x 22.8 m)."""
    model = FlightModel("ardupilot", 8.0)
    legs = model.leg_times(np.array([(0.0, 0.0), (100.0, 0.0)]))
    assert legs == pytest.approx([100 / 8 + 8 / 2.5 + 2.5 / 1.0])


def test_ardupilot_blends_a_straight_waypoint_away() -> None:
    """Going straight on, the next leg's acceleration overlaps this one's deceleration
    entirely (their speeds add up to the cruise speed), so a waypoint in the middle of a
    straight line costs only the per-waypoint constant."""
    model = FlightModel("ardupilot", 8.0)
    whole = model.leg_times(np.array([(0.0, 0.0), (100.0, 0.0)])).sum()
    halves = model.leg_times(np.array([(0.0, 0.0), (50.0, 0.0), (100.0, 0.0)])).sum()
    assert halves == pytest.approx(whole + fm.ARDUPILOT_WAYPOINT_S, abs=1e-6)


def test_px4_corner_speed_is_computemaxspeedinwaypoint() -> None:
    """sqrt(MPC_XY_TRAJ_P * MPC_ACC_HOR * NAV_ACC_RAD * tan(alpha / 2)), alpha the inner
    angle: a right angle passes at sqrt(0.5 * 3 * 2) = sqrt(3) m/s, a reversal stops."""
    speeds = FlightModel("px4", 8.0)._px4_corner_speed(np.array([90.0, 180.0, 0.0]))
    np.testing.assert_allclose(speeds, [math.sqrt(3.0), 0.0, 8.0], atol=1e-3)


def test_vertical_phases_follow_each_firmwares_rates() -> None:
    px4, ardupilot = FlightModel("px4", 8.0), FlightModel("ardupilot", 8.0)
    # PX4: the ramp, 10 m at MPC_TKO_SPEED 1.5, 30 m at MPC_Z_V_AUTO_UP 3, its stop.
    assert px4.takeoff_s(40.0) == pytest.approx(fm.PX4_TAKEOFF_EXTRA_S + 3.0 + 10 / 1.5 + 10 + 1)
    # PX4 lands at MPC_Z_V_AUTO_DN 1.5 down to 10 m, then at MPC_LAND_SPEED 0.7.
    assert px4.landing_s(40.0) == pytest.approx(30 / 1.5 + 10 / 0.7 + fm.PX4_TOUCHDOWN_S)
    # ArduPilot: WPNAV_SPEED_DN 1.5 m/s to LAND_ALT_LOW 10 m, then LAND_SPEED 0.5 m/s.
    assert ardupilot.landing_s(40.0) == pytest.approx(30 / 1.5 + 10 / 0.5 +
                                                      fm.ARDUPILOT_TOUCHDOWN_S)


def test_the_vehicles_own_parameters_change_the_model() -> None:
    assert FlightModel("px4", 8.0, {"MPC_XY_VEL_MAX": 5.0}).cruise_m_s == 5.0
    assert FlightModel("ardupilot", 15.0).cruise_m_s == 15.0  # DO_CHANGE_SPEED as given
    points = np.array([(0.0, 0.0), (60.0, 0.0), (60.0, 60.0), (0.0, 60.0)])
    default = FlightModel("ardupilot", 8.0).leg_times(points).sum()
    gentle = FlightModel("ardupilot", 8.0, {"WPNAV_ACCEL": 100.0}).leg_times(points).sum()
    assert gentle > default
    assert FlightModel("px4", 8.0, {"NAV_ACC_RAD": 10.0}).acceptance_radius_m == 10.0


def test_an_rtl_climbs_to_the_return_altitude_and_flies_home_at_the_rtl_speed() -> None:
    px4 = FlightModel("px4", 8.0, {"RTL_RETURN_ALT": 60.0})
    assert px4.return_altitude_m(40.0) == 60.0
    assert px4.rtl_speed_m_s == 5.0  # MPC_XY_CRUISE
    low = FlightModel("px4", 8.0).rtl_s(300.0, 40.0)
    assert px4.rtl_s(300.0, 40.0) > low  # the climb and the longer descent


@settings(max_examples=60, deadline=None)
@given(firmware=st.sampled_from(FIRMWARES), speed=st.floats(2.0, 12.0),
       length_in=st.floats(30.0, 300.0), length_out=st.floats(30.0, 300.0),
       turns=st.lists(st.floats(0.0, 180.0), min_size=2, max_size=2))
def test_a_sharper_turn_never_takes_less_time(firmware, speed, length_in, length_out, turns):
    """For legs long enough to brake on (on legs of a few metres PX4's carried speed can
    exceed what the leg can brake from). Within 1 %: PX4 cuts a sharp corner (it switches
    NAV_ACC_RAD early), which at walking pace is worth about what the turn costs."""
    model = FlightModel(firmware, speed)
    gentle, sharp = sorted(turns)
    assert (model.leg_times(corner(length_in, length_out, sharp)).sum()
            >= 0.99 * model.leg_times(corner(length_in, length_out, gentle)).sum())


@settings(max_examples=60, deadline=None)
@given(firmware=st.sampled_from(FIRMWARES), speed=st.floats(2.0, 12.0),
       lengths=st.lists(st.floats(0.5, 500.0), min_size=2, max_size=2),
       turn=st.floats(0.0, 180.0))
def test_a_longer_leg_never_takes_less_time_nor_beats_the_cruise_speed(
        firmware, speed, lengths, turn):
    model = FlightModel(firmware, speed)
    short, long = sorted(lengths)
    t_short = model.leg_times(corner(short, 50.0, turn))
    t_long = model.leg_times(corner(long, 50.0, turn))
    assert t_long[0] >= t_short[0] - 1e-6
    assert t_long.sum() >= (long + 50.0) / model.cruise_m_s - 1.0  # at most a corner's constant


def test_a_sortie_stops_before_it_lands_and_counts_take_off_and_landing() -> None:
    model = FlightModel("px4", 8.0)
    points = np.array([(0.0, 0.0), (80.0, 0.0), (80.0, 80.0), (0.0, 0.0)])
    time = model.sortie_time(points, 40.0, "land")
    legs = model.leg_times(points[:-1]).sum() + model.leg_times(points[-2:]).sum()
    assert time.legs_s == pytest.approx(legs)
    assert time.total_s == pytest.approx(model.takeoff_s(40.0) + legs + model.landing_s(40.0))
    rtl = model.sortie_time(points, 40.0, "rtl")
    assert rtl.legs_s == pytest.approx(model.leg_times(points[:-1]).sum())
    assert rtl.landing_s == pytest.approx(model.rtl_s(math.hypot(80.0, 80.0), 40.0))


def test_candidate_times_charge_the_turn_at_the_start() -> None:
    model = FlightModel("px4", 8.0)
    ends = np.array([(100.0, 0.0), (0.0, 0.0)])  # straight on, and back
    straight, back = model.candidate_times((50.0, 0.0), (0.0, 0.0), ends)
    assert back > straight
    from_rest = model.candidate_times((50.0, 0.0), None, ends[:1])[0]
    assert from_rest > straight


# -- wind --------------------------------------------------------------------------------

def test_a_wind_forecast_is_carried_to_the_flight_altitude_and_turned_into_the_frame() -> None:
    """A west wind (from 270) blows towards the east; below 60 m it weakens as the square
    root of the height (ArduPilot SITL's profile), above it stays as at 60 m."""
    west = fm.Wind(8.0, 270.0)
    assert west.speed_at(fm.WIND_REFERENCE_M) == pytest.approx(8.0)
    assert west.speed_at(40.0) == pytest.approx(8.0 * math.sqrt(40.0 / 60.0))
    assert west.speed_at(100.0) == pytest.approx(8.0)
    at_flight = fm.Wind(6.5, 270.0, height_m=40.0)
    assert at_flight.speed_at(40.0) == pytest.approx(6.5)
    assert at_flight.speed_at(60.0) == pytest.approx(6.5 / math.sqrt(40.0 / 60.0))
    assert at_flight.text() == "6.5@270@40" and west.text() == "8@270"
    east, north = west.velocity_at(60.0)
    assert (east, north) == pytest.approx((8.0, 0.0), abs=1e-9)
    assert fm.Wind(5.0, 0.0).velocity_at(60.0) == pytest.approx((0.0, -5.0), abs=1e-9)
    # In a grid turned 90 degrees (x north), the east-blowing wind points along -y.
    assert west.velocity_at(60.0, 90.0) == pytest.approx((0.0, -8.0), abs=1e-9)
    with pytest.raises(ValueError, match="wind speed"):
        fm.Wind(-1.0, 0.0)


def test_ardupilot_holds_its_ground_speed_until_the_airframe_cannot() -> None:
    """Downwind and across a moderate wind the cruise speed holds; upwind the leg is flown
    at the top airspeed less the headwind."""
    model = FlightModel("ardupilot", 8.0, wind_m_s=(6.0, 0.0))
    speeds = model.ground_speeds(np.array([(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)]))
    top = fm.ARDUPILOT_AIRSPEED_MAX_M_S
    assert speeds[0] == pytest.approx(8.0)
    assert speeds[1] == pytest.approx(min(8.0, math.sqrt(top**2 - 36.0)))
    assert speeds[2] == pytest.approx(min(8.0, top - 6.0))
    # The upwind leg is the S-curve at that ground speed: L/V plus the ramp, V/A + A/J, or
    # 2 sqrt(V/J) below A^2/J (WPNAV defaults: A 2.5 m/s2, J 1 m/s3).
    upwind = model.leg_times(np.array([(0.0, 0.0), (-400.0, 0.0)]))[0]
    slow = top - 6.0
    ramp = slow / 2.5 + 2.5 if slow >= 6.25 else 2.0 * math.sqrt(slow)
    assert upwind == pytest.approx(400.0 / slow + ramp)


def test_px4_keeps_the_calm_air_model() -> None:
    points = np.array([(0.0, 0.0), (300.0, 0.0), (300.0, 200.0), (0.0, 50.0)])
    windy = FlightModel("px4", 8.0, wind_m_s=(7.0, 3.0))
    assert not windy.windy
    np.testing.assert_array_equal(windy.leg_times(points),
                                  FlightModel("px4", 8.0).leg_times(points))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-300, 300), st.floats(-300, 300)), min_size=2, max_size=8),
       st.floats(0.0, 10.0), st.floats(0.0, 360.0))
def test_wind_never_shortens_an_ardupilot_sortie(points, speed, from_deg) -> None:
    """Ground speed is held at most at the cruise, and the wind costs time at waypoints:
    no polyline is flown faster in wind than in calm air; no wind is calm air exactly."""
    polyline = np.array(points, float)
    wind = fm.Wind(speed, from_deg).velocity_at(40.0)
    calm = FlightModel("ardupilot", 8.0).sortie_time(polyline, 40.0, "rtl").total_s
    windy = FlightModel("ardupilot", 8.0, wind_m_s=wind).sortie_time(polyline, 40.0, "rtl")
    assert windy.total_s >= calm - 1e-6
    still = FlightModel("ardupilot", 8.0, wind_m_s=(0.0, 0.0)).sortie_time(polyline, 40.0, "rtl")
    assert still.total_s == calm
