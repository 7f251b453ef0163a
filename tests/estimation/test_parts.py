"""Every registered part passes its conformance suite (estimation.testing), no hand-kept lists.

The vehicle models, the sensor kinds (a component of each, on a team large
enough for it) and the filters come from the registries, plug-ins included.
"""

import pytest

from estimation import filters, models, sensors, testing
from estimation.sensors import BeaconBearing, BeaconRange, PairSensor, VehicleSensor


@pytest.mark.parametrize("name", models.model_names())
def test_vehicle_model_conforms(name):
    testing.check_vehicle_model(models.model_class(name))


def _component(cls):
    if cls is BeaconRange:
        return BeaconRange(0.5, (400.0, -150.0, 120.0), (0, 2))
    if cls is BeaconBearing:
        return BeaconBearing(0.5, (400.0, -150.0), (0, 2))
    if issubclass(cls, PairSensor):
        return cls(cls.default_sigma, ((0, 1), (2, 0)))
    if issubclass(cls, VehicleSensor):
        return cls(cls.default_sigma, (0, 2))
    pytest.skip(f"no generic component for {cls.__name__}")


@pytest.mark.parametrize("name", list(sensors.sensor_kinds()))
@pytest.mark.parametrize("seed", [0, 1])
def test_sensor_kind_conforms(name, seed):
    component = _component(sensors.sensor_kinds()[name])
    if name == "altimeter":  # only a vehicle with a state altitude carries one
        with pytest.raises(ValueError, match="altimeter on vehicle 1: its model .* no altitude"):
            testing.check_sensor(component, seed=seed, n=3)
        return
    testing.check_sensor(component, seed=seed, n=3)


@pytest.mark.parametrize("name", list(sensors.sensor_kinds()))
def test_sensor_kind_conforms_on_a_mixed_team(name):
    """Airplanes 1 and 3, a ground vehicle 2 at a known altitude: rows in 3-D."""
    testing.check_sensor(_component(sensors.sensor_kinds()[name]), team=testing.mixed_team(3))


@pytest.mark.parametrize("name", filters.filter_names())
def test_filter_conforms(name):
    testing.check_filter(name)


def test_a_model_whose_jacobian_cannot_be_applied_in_place_is_refused():
    class Bad(models.VehicleModel):
        name = "bad"
        state_names = ("x", "y", "theta")
        control_names = ("v", "omega")
        position, heading, angles = (0, 1), 2, (2,)
        state_entries = ((0, 2), (2, 1))  # row 2 is written and read
        control_entries = ((0, 0),)
        noise_keys = ("sigma_speed", "sigma_turn_rate")

    with pytest.raises(ValueError, match="reads row 2, which another entry writes|reads row 1"):
        models.register_model(Bad)


@pytest.mark.parametrize(
    "steering", [((0, "lateral"),), ((1, "sideways"),), ((2, "vertical"),), ((1, "vertical"),)]
)
def test_check_vehicle_model_refuses_bad_steering(steering):
    from estimation.models.unicycle import Unicycle

    bad = type("BadSteering", (Unicycle,), {"steering": steering})
    with pytest.raises(AssertionError):
        testing.check_vehicle_model(bad)
