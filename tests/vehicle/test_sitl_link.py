"""rangedock fly over a bad radio and on a signed link, against the real ArduCopter SITL.

* over UDP through the relay (udp_relay.py: seeded loss, 100-300 ms of vehicle-time latency and
  jitter each way), at 20 % and 30 % loss: the take-off completes (commands resent, confirmed from
  the vehicle's state), the docking ends docked, or at 30 % with a clear line and the vehicle on
  the ground or hovering; the flight's JSON measures the loss the relay made;
* with a signing key installed over SITL's first port (``rangedock signing setup``), on its second
  port (tcp:127.0.0.1:5762, where ArduPilot enforces signing): without ``--signing-key`` one line
  naming it, exit 2, within 10 s; with it the flight docks while forged commands (unsigned, and
  signed with another key) are injected both ways, and change nothing.

Each case runs sitl_driver.py in a private network namespace, as test_sitl_flights.py does.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import pytest
from namespaces import run_sitl_driver

pytestmark = pytest.mark.slow

DRIVER = Path(__file__).with_name("sitl_driver.py")
GUIDED, LAND, LOITER = 4, 9, 5


@cache
def drive(case: str, tmp: str) -> dict[str, Any]:
    return run_sitl_driver(DRIVER, case, tmp, timeout=600)


@pytest.fixture(scope="module")
def workdir(ardupilot_sitl: Path, tmp_path_factory: pytest.TempPathFactory) -> str:
    return str(tmp_path_factory.mktemp("sitl_link"))


@pytest.mark.parametrize("percent", [20, 30])
def test_a_flight_over_a_lossy_late_link_takes_off_and_docks(workdir: str, percent: int) -> None:
    r = drive(f"lossy{percent}", workdir)
    relay, f = r["relay"], r["flight"]
    # the relay did what it says: the loss each way, 100-300 ms of vehicle time (and the order kept)
    assert relay["down"]["received"] > 2000 and relay["up"]["received"] > 200
    for way in ("down", "up"):
        assert relay[way]["loss"] == pytest.approx(percent / 100, abs=0.04)
        assert 0.09 <= relay[way]["delay_vehicle_s"]["p05"] and relay[way]["delay_vehicle_s"]["median"] <= 0.31
    if percent == 30 and not (f and f["docked"]):  # 30 %: docked, or one clear line, on the ground or hovering
        assert r["returncode"] in (1, 2), r["stderr"]
        last = r["stderr"].strip().splitlines()[-1]
        assert last.startswith(("rangedock fly: error:", "fly:")), r["stderr"]
        assert f is None or f["stop_reason"] in ("fault", "time limit", "heartbeat lost", "link error")
        return
    assert r["returncode"] == 0, r["stderr"]
    assert f["docked"] and f["final_planar_distance_m"] <= 2.0
    # the JSON's loss, from the sequence numbers, is the relay's within 3 points
    q = f["link"]
    assert q["loss"] == pytest.approx(relay["down"]["loss"], abs=0.03)
    assert q["messages_expected"] > 2000 and q["round_trips"] >= 10
    # the round trip on the vehicle's clock: two ways of 100-300 ms, and past one period of 0.1 s: warned
    assert 0.2 <= q["round_trip_s"] <= 0.75
    assert any("round trip" in w for w in f["link_warnings"])
    assert "fly: warning: the round trip" in r["stderr"]
    log_tail = Path(r["log"]).read_text().strip().splitlines()[-1]
    assert log_tail.startswith("# link: loss ") and "warning: the round trip" in log_tail


def test_signing_keeps_strangers_out_and_names_the_key_to_a_pilot_without_it(workdir: str) -> None:
    r = drive("signing", workdir)
    assert r["setup"]["returncode"] == 0, r["setup"]["stderr"]
    assert "signs with the key" in r["setup"]["stderr"]
    # without the key: one line naming --signing-key, exit 2, within 10 s
    u = r["unsigned"]
    assert u["returncode"] == 2, u["stderr"]
    (line,) = u["stderr"].strip().splitlines()
    assert "--signing-key" in line and "ignores our unsigned commands" in line
    assert u["wall_s"] < 10.0
    # with it: docked, though strangers sent LAND and a forced disarm to the vehicle and a LOITER
    # heartbeat to rangedock, each unsigned and signed with another key, 5 s into the docking
    assert r["returncode"] == 0, r["stderr"]
    f = r["flight"]
    assert f["docked"] and f["stop_reason"] == "docked"
    assert f["link"]["signing"] and f["link"]["vehicle_signs"]
    refused = f["link"]["signature_rejections"]
    assert refused.get("bad signature", 0) >= 3 and refused.get("unsigned", 0) >= 3  # the forged heartbeats
    modes_after = {m for t, m in r["mode_changes"] if t is not None and t >= r["forged_t"]}
    assert modes_after <= {GUIDED}, r["mode_changes"]  # the vehicle took neither LAND nor anything else
    watched = [m for t, _, _, _, m, _, _ in r["track"] if t >= r["forged_t"]]
    assert watched and set(watched) == {GUIDED}  # the observer on the first port saw GUIDED throughout
    # the key is never written anywhere: not the passphrase, not its hash
    for text in (r["json_text"], r["log_text"], r["stderr"], r["stdout"], r["setup"]["stderr"], u["stderr"]):
        assert r["key_hex"] not in text and r["passphrase"] not in text


def test_a_link_too_poor_to_fly_is_one_line_on_the_ground(workdir: str) -> None:
    r = drive("lossy60", workdir)
    assert r["returncode"] == 2 and r["flight"] is None
    (line,) = r["stderr"].strip().splitlines()
    assert line.startswith("rangedock fly: error:") and "too poor to fly" in line
    loss = float(line.split("it loses ")[1].split(" %")[0]) / 100
    assert loss == pytest.approx(r["relay"]["down"]["loss"], abs=0.03)  # the loss the relay made
    vehicle = r["relay"]["vehicle"]
    assert vehicle["armed"] is False and abs(vehicle["height_m"]) < 0.3  # never armed: on the ground


def test_a_take_off_lost_until_arducopter_disarms_is_armed_and_sent_again(workdir: str) -> None:
    # the failed 20 % flight: "Arming motors", every take-off lost, "Disarming motors" (its
    # auto-disarm on the ground, DISARM_DELAY 10 s); here the relay loses the first 14 take-offs
    r = drive("takeoff_lost", workdir)
    assert r["relay"]["up"]["commands_dropped"] == {"22": 14}
    assert r["returncode"] == 0, r["stderr"]
    f = r["flight"]
    assert f["docked"]
    launch = f["launch"]
    assert launch["rearms"] >= 1 and launch["arm_sent"] >= 2  # disarmed by ArduCopter, armed again
    # sent until one got through; its answer may be lost too (20 % down): the climb confirms it,
    # not COMMAND_ACK (a CI run saw 17 sent, 0 answered, and the vehicle docked)
    assert launch["takeoff_sent"] > 14 and launch["takeoff_answered"] <= launch["takeoff_sent"] - 14
