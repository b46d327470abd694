"""Vehicle URLs → vehicles: each driver parses its own URL; clear errors for bad ones."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from swarm_agent.core.geo import Origin
from swarm_agent.core.params import BehaviourParams
from swarm_agent.sim.vehicle import SimVehicle
from swarm_agent.vehicles.base import VehicleError
from swarm_agent.vehicles.drivers import DRIVERS, check_vehicle_url, driver, schemes
from swarm_agent.vehicles.factory import open_vehicle
from swarm_agent.vehicles.mavsdk_vehicle import MavsdkVehicle
from swarm_agent.vehicles.sim_url import given_start

ORIGIN = Origin(47.397742, 8.545594, 488.0)


def test_each_scheme_has_one_driver() -> None:
    all_schemes = schemes()
    assert len(all_schemes) == len(set(all_schemes))
    assert set(all_schemes) == {"sim", "udp", "udpin", "udpout", "tcp", "tcpin", "tcpout", "serial"}
    for name in DRIVERS:
        mod = importlib.import_module(name)
        assert callable(mod.parse_url) and callable(mod.open_url)


def test_urls_open_the_vehicle_of_their_driver() -> None:
    sim = open_vehicle("sim://?start=3,4&gps=ideal", ORIGIN, BehaviourParams())
    assert isinstance(sim, SimVehicle)
    mav = open_vehicle("udp://:14540", ORIGIN, BehaviourParams(), autopilot="px4")
    assert isinstance(mav, MavsdkVehicle)
    assert driver("tcpin://0.0.0.0:5760") is importlib.import_module(DRIVERS[1])


@pytest.mark.parametrize(
    "url",
    ["sim://", "sim://?start=1,-2&seed=3&gps=ideal&id=2", "udp://:14540", "serial:///dev/ttyS0"],
)
def test_good_urls_pass_the_check(url: str) -> None:
    assert check_vehicle_url(url) == url


@pytest.mark.parametrize(
    ("url", "error", "message"),
    [
        ("mavlink://:14540", ValueError, "unknown scheme 'mavlink' (use one of sim://, udp://"),
        ("sim://host", ValueError, "sim:// takes options only"),
        ("sim://?start=1", ValueError, "start must be two numbers"),
        ("sim://?speed=3", ValueError, "unknown option 'speed'"),
        ("udp://127.0.0.1", VehicleError, "needs a port"),
        ("udp://:0", VehicleError, "port must be 1..65535"),
        ("serial://", VehicleError, "needs a device"),
        ("serial:///dev/ttyACM0:fast", VehicleError, "baud rate after ':'"),
        ("serial:///dev/ttyACM0?baud=0", VehicleError, "baud rate must be a positive integer"),
    ],
)
def test_bad_urls_name_the_url_and_the_problem(
    url: str, error: type[Exception], message: str
) -> None:
    for attempt in (check_vehicle_url, lambda u: open_vehicle(u, ORIGIN, BehaviourParams())):
        with pytest.raises(error, match="vehicle url") as info:
            attempt(url)
        assert message in str(info.value) and repr(url) in str(info.value)


def test_given_start_only_when_named() -> None:
    assert given_start("sim://?start=-2.5,7") == (-2.5, 7.0)
    assert given_start("sim://?seed=4") is None


def test_checking_a_sim_url_does_not_load_the_simulator() -> None:
    code = (
        "import sys\n"
        "from swarm_agent.config.profile import check_vehicle_url\n"
        "check_vehicle_url('sim://?start=1,2')\n"
        "check_vehicle_url('udp://:14540')\n"
        "print(sorted(m for m in sys.modules if m.startswith(('swarm_agent.sim', 'mavsdk'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
