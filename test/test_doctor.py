"""`rlg doctor` against the emulators: the real dynamixel_sdk talks to emulated AX-18As on a
pseudo-terminal (through ``served_port``: each write returns once the emulator has answered,
so what the scan sees depends on the servos alone, not on thread timing), and the MPU-6050
driver reads the emulated register map behind smbus2's interface. Each fault named in issue 16
(a missing servo, a servo at another baud rate, two servos on one id, a clone IMU, the 16 ms
latency timer) must turn into a finding with its fix. Scans are limited to ids 0-7 and two
baud rates to keep the tests quick (the command scans 0-253 at four rates).
"""

import dataclasses
import json
import os
import subprocess
import sys

import pytest
import yaml

from rlg_nodes import cli
from rlg_nodes.bringup import doctor
from rlg_nodes.commands import doctor as doctor_cmd
from rlg_nodes.drivers import ax18_table as t
from rlg_nodes.emulators.ax18 import ServoBusEmulator
from rlg_nodes.emulators.mpu6050 import Mpu6050Emulator
from rlg_nodes.ros.node_params import section_values

IDS = range(0, 8)
BAUDS = (1_000_000, 57_600)


@pytest.fixture(scope="module")
def expected():
    return doctor.Expected.from_sections(section_values(None, "servo_bridge"),
                                         section_values(None, "imu_node"))


@pytest.fixture
def emu():
    e = ServoBusEmulator((1, 2, 3, 4), clock="stepped", return_delay_us=0)
    yield e
    e.close()


@pytest.fixture
def imu():
    return Mpu6050Emulator(seed=3)


def run(expected, emu, imu, tmp_path, address_bus=1, **kw):
    """The doctor on the emulated servo bus and one emulated I2C bus (number address_bus)."""
    def bus_factory(n):
        if n != address_bus:
            raise OSError(2, f"No such file or directory: '/dev/i2c-{n}'")
        imu.closed = False  # opening /dev/i2c-N again reaches the same chip
        return imu
    kw.setdefault("i2c_buses", [address_bus])
    return doctor.run_doctor(expected, "test", ports=[emu.port], discover=False, ids=IDS,
                             bauds=BAUDS, port_factory=emu.served_port, bus_factory=bus_factory,
                             latency_root=tmp_path / "usb-serial", **kw)


def problems(report):
    return {f.check: f for f in report.findings if not f.ok}


def set_latency_timer(root, port, ms):
    d = root / "usb-serial" / os.path.basename(os.path.realpath(port))
    d.mkdir(parents=True, exist_ok=True)
    (d / "latency_timer").write_text(f"{ms}\n")
    return d / "latency_timer"


def test_a_healthy_gear_is_all_right(expected, emu, imu, tmp_path):
    report = run(expected, emu, imu, tmp_path)
    assert problems(report) == {}, [f.what for f in report.findings if not f.ok]
    assert report.ok
    [scan] = report.ports
    assert [(s.servo_id, s.baud, s.model) for s in scan.servos] == [
        (i, 1_000_000, t.AX18_MODEL_NUMBER) for i in (1, 2, 3, 4)]
    assert scan.servos[0].registers["return_delay_time"] == 0
    assert scan.bauds == BAUDS and scan.ids == (0, 7) and scan.id_count == 8
    [bus] = report.buses
    [dev] = bus.devices
    assert (dev.bus, dev.address, dev.who_am_i) == (1, 0x68, 0x68)
    assert dev.accel_norm_g == pytest.approx(1.0, abs=0.02)
    lines = yaml.safe_load(report.parameter_yaml)
    assert lines["servo_bridge"]["ros__parameters"] == {
        "port": emu.port, "baud_rate": 1_000_000, "servo_ids": [1, 2, 3, 4]}
    assert lines["imu_node"]["ros__parameters"] == {
        "i2c_bus": 1, "i2c_device_path": "", "i2c_address": 0x68, "accept_clone": False}


def test_a_missing_servo(expected, emu, imu, tmp_path):
    emu.drop_servo(3)  # its cable is out
    found = problems(run(expected, emu, imu, tmp_path))
    assert list(found) == ["servo 3 (right_hip)"]
    f = found["servo 3 (right_hip)"]
    assert "missing" in f.what and "1000000, 57600" not in f.what
    assert "57600, 1000000" in f.what and "cable" in f.fix and "register 3" in f.fix


def test_a_servo_at_another_baud_rate_and_its_fix(expected, emu, imu, tmp_path):
    emu.set_register(2, "baud_rate", 34)  # 57600 bit/s
    report = run(expected, emu, imu, tmp_path)
    found = problems(report)
    assert list(found) == ["servo 2 (left_knee)"]
    f = found["servo 2 (left_knee)"]
    assert "at 57600 bit/s, servo_bridge expects 1000000" in f.what
    code = doctor.baud_fix_code(emu.port, 57_600, 2, 1_000_000)
    assert doctor.shell_python(code) in f.fix
    assert yaml.safe_load(report.parameter_yaml)["servo_bridge"]["ros__parameters"][
        "servo_ids"] == [1, 2, 3, 4], "the file's ids (with a comment): only 3 at 1 Mbit/s"
    # the fix as printed, run by another process through its own SDK: the write reaches the
    # emulator (which takes in its 8 bytes here) and the servo answers at 1 Mbit/s
    rx0 = emu.stats.rx_bytes
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, timeout=120)
    emu.serve_until(rx0 + 8)
    assert emu.register(2, "baud_rate") == 1
    assert run(expected, emu, imu, tmp_path).ok


def test_two_servos_answering_one_id(expected, emu, imu, tmp_path):
    emu.add_servo(4, position_rad=0.3)  # two servos set to id 4, standing apart
    report = run(expected, emu, imu, tmp_path)
    found = problems(report)
    assert list(found) == ["servo 4 (right_knee)"]
    assert "two servos answer as this id" in found["servo 4 (right_knee)"].what
    assert "one at a time" in found["servo 4 (right_knee)"].fix
    [servo4] = [s for s in report.ports[0].servos if s.servo_id == 4]
    assert servo4.garbled and emu.stats.collisions > 0


def test_a_servo_with_an_id_the_file_does_not_name(expected, imu, tmp_path):
    with ServoBusEmulator((1, 2, 3, 4, 6), clock="stepped", return_delay_us=0) as emu:
        found = problems(run(expected, emu, imu, tmp_path))
    assert list(found) == ["servo 6"]
    assert "not in servo_bridge's servo_ids" in found["servo 6"].what


def test_angle_limits_that_cut_the_joint_range_and_wheel_mode(expected, emu, imu, tmp_path):
    emu.set_register(1, "ccw_angle_limit", 500)  # the left hip reaches tick 594
    emu.set_register(3, "ccw_angle_limit", 0)
    emu.set_register(3, "cw_angle_limit", 0)
    found = problems(run(expected, emu, imu, tmp_path))
    assert set(found) == {"servo 1 (left_hip)", "servo 3 (right_hip)"}
    lo, hi = expected.servo_tick_ranges[0]
    assert f"[0, 500] do not cover the joint's range [{lo}, {hi}]" in found[
        "servo 1 (left_hip)"].what
    assert "wheel mode" in found["servo 3 (right_hip)"].what


def test_a_low_supply_and_an_overload(expected, emu, imu, tmp_path):
    emu.set_voltage(1, 7.0)
    emu.set_error_bits(2, t.ERROR_MASK["overload"])
    found = problems(run(expected, emu, imu, tmp_path))
    assert set(found) == {"servo 1 (left_hip)", "servo 2 (left_knee)"}
    assert "supply 7.0 V" in found["servo 1 (left_hip)"].what
    assert "overload" in found["servo 2 (left_knee)"].what


def test_the_16_ms_latency_timer(expected, emu, imu, tmp_path):
    path = set_latency_timer(tmp_path, emu.port, 16)
    report = run(expected, emu, imu, tmp_path)
    found = problems(report)
    assert list(found) == [f"port {emu.port} latency"]
    f = found[f"port {emu.port} latency"]
    assert "16 ms" in f.what and doctor.UDEV_RULE in f.fix and f"tee {path}" in f.fix
    assert report.ports[0].sdk_latency_ms == 16, "the scan waits out the adapter's timer"
    set_latency_timer(tmp_path, emu.port, 1)
    assert run(expected, emu, imu, tmp_path).ok


@pytest.mark.parametrize("who, fixed_by_clone", [(0x98, True), (0x70, False)])
def test_an_imu_that_is_not_an_mpu6050(expected, emu, imu, tmp_path, who, fixed_by_clone):
    imu.set_who_am_i(who)
    report = run(expected, emu, imu, tmp_path)
    found = problems(report)
    assert list(found) == ["IMU bus 1 0x68"]
    f = found["IMU bus 1 0x68"]
    assert f"WHO_AM_I 0x{who:02x}" in f.what
    [dev] = report.buses[0].devices
    assert dev.accel_norm_g == pytest.approx(1.0, abs=0.02), "its samples are still read"
    params = yaml.safe_load(report.parameter_yaml)["imu_node"]["ros__parameters"]
    assert params["accept_clone"] is fixed_by_clone
    accepting = dataclasses.replace(expected, accept_clone=True)
    assert run(accepting, emu, imu, tmp_path).ok is fixed_by_clone
    if not fixed_by_clone:
        assert "MPU-6500" in f.what and "genuine MPU-6050" in f.fix


def test_an_imu_at_the_other_address_and_bus(expected, emu, tmp_path):
    imu = Mpu6050Emulator(address=0x69, seed=4)
    report = run(expected, emu, imu, tmp_path, address_bus=3, i2c_buses=[1, 3])
    found = problems(report)
    assert set(found) == {"I2C bus 1", "IMU bus 3 0x69"}
    assert "enable I2C" in found["I2C bus 1"].fix
    assert "i2c_bus: 3 and i2c_address: 105" in found["IMU bus 3 0x69"].fix
    params = yaml.safe_load(report.parameter_yaml)["imu_node"]["ros__parameters"]
    assert (params["i2c_bus"], params["i2c_address"]) == (3, 0x69)


def test_an_imu_at_rest_that_does_not_read_1_g(expected, emu, imu, tmp_path):
    imu.set_motion((0.0, 0.0, 5.0), (0.0, 0.0, 0.0))  # half a g: a fake or damaged part
    found = problems(run(expected, emu, imu, tmp_path))
    assert "expected 1 g" in found["IMU bus 1 0x68"].what


def test_nothing_connected(expected, tmp_path):
    report = doctor.run_doctor(expected, ports=(), i2c_buses=(), discover=True,
                               list_ports=list, i2c_dev_dir=tmp_path)
    assert [f.check for f in report.findings if not f.ok] == [
        "serial adapters", *(f"servo {i} ({j})" for i, j in zip(
            (1, 2, 3, 4), doctor.JOINTS, strict=True)), "I2C buses"]


def test_discovery_lists_adapters_and_buses(tmp_path):
    for name in ("i2c-1", "i2c-10", "i2c-x", "tty0"):
        (tmp_path / name).touch()
    assert doctor.find_i2c_buses([3], tmp_path) == [1, 3, 10]
    link = tmp_path / "ttyDXL"
    os.symlink("/dev/null", link)
    listed = [("/dev/null", "U2D2"), ("/dev/zero", "other")]
    assert doctor.find_serial_ports([str(link)], lambda: listed) == [
        (str(link), "U2D2"), ("/dev/zero", "other")]


def test_scan_timing_figures():
    assert doctor.scan_latency_ms(None) == 2 and doctor.scan_latency_ms(1) == 2
    assert doctor.scan_latency_ms(16) == 16
    assert doctor.scan_upper_bound_s(254, 4, 16) == pytest.approx(254 * 4 * 0.034)
    with pytest.raises(ValueError, match="baud rate 250000"):
        doctor.scan_port("/dev/null", bauds=[250_000])
    with pytest.raises(ValueError, match="servo id 254"):
        doctor.scan_port("/dev/null", ids=[254])


def test_a_port_that_cannot_be_opened(expected, imu, tmp_path):
    report = doctor.run_doctor(expected, ports=[str(tmp_path / "ttyUSB9")], i2c_buses=[1],
                               discover=False, ids=IDS, bauds=BAUDS,
                               bus_factory=lambda n: imu, latency_root=tmp_path)
    [f] = [f for f in report.findings if f.check == f"port {tmp_path / 'ttyUSB9'}"]
    assert not f.ok and "cannot open" in f.what and "dialout" in f.fix


# -- the command ------------------------------------------------------------------------------


def command(argv, emu, imu, capsys):
    args = cli.build_parser().parse_args(["doctor", "--only", "--port", emu.port,
                                          "--i2c-bus", "1", "--ids", "0-7", *argv])
    def bus_factory(n):
        imu.closed = False  # opening /dev/i2c-N again reaches the same chip
        return imu
    rc = doctor_cmd.run(args, port_factory=emu.served_port, bus_factory=bus_factory,
                        between_reads=None)
    return rc, capsys.readouterr()


def test_json_is_one_object_and_the_exit_code_says_if_all_is_right(emu, imu, capsys):
    rc, out = command(["--json", "--baud", "1000000"], emu, imu, capsys)
    report = json.loads(out.out)
    assert rc == 0 and report["ok"] is True
    assert set(report) == {"ok", "config", "expected", "ports", "i2c", "findings",
                           "parameter_yaml"}
    [port] = report["ports"]
    assert port["bauds"] == [1_000_000] and [s["id"] for s in port["servos"]] == [1, 2, 3, 4]
    assert port["servos"][0]["baud_register_bit_s"] == 1_000_000
    assert report["i2c"][0]["devices"][0]["chip"] == "MPU-6050"
    emu.drop_servo(1)
    rc, out = command(["--json", "--baud", "1000000"], emu, imu, capsys)
    report = json.loads(out.out)
    assert rc == 1 and report["ok"] is False
    assert [f["check"] for f in report["findings"] if not f["ok"]] == ["servo 1 (left_hip)"]


def test_the_table(emu, imu, capsys):
    emu.drop_servo(2)
    rc, out = command(["--baud", "1000000"], emu, imu, capsys)
    assert rc == 1
    rows = out.out.splitlines()
    row = next(r for r in rows if "servo 2 (left_knee)" in r)
    assert row.split()[0] == "FIX" and "missing" in row
    assert rows[rows.index(row) + 1].strip().startswith("-> check its cable")
    assert next(r for r in rows if "servo 1 (left_hip)" in r).split()[0] == "OK"
    assert "1 problem found" in rows
    yaml_text = "\n".join(rows[rows.index("Parameter-file lines that match what was found:")
                               + 2:])
    assert "servo_bridge" in yaml.safe_load(yaml_text)


@pytest.mark.parametrize("argv, says", [
    (["--ids", "300"], "--ids '300': expected ids 0..253"),
    (["--ids", "1-x"], "--ids '1-x': expected a range A-B"),
    (["--baud", "250000"], "--baud 250000: expected one dynamixel_sdk sets"),
    (["--i2c-bus", "-1"], "--i2c-bus -1: expected a bus number 0..255"),
    (["--only"], "--only: expected at least one --port or --i2c-bus"),
    (["--config", "/nonexistent/gear.yaml"], "/nonexistent/gear.yaml"),
])
def test_bad_usage_is_one_line_and_exit_2(argv, says, capsys):
    assert cli.main(["doctor", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rlg doctor: ") and says in err


def test_the_command_starts_no_ros():
    code = ("import sys; from rlg_nodes import cli; "
            "rc = cli.main(['doctor', '--only', '--i2c-bus', '250', '--json']); "
            "print('rclpy' in sys.modules, rc, file=sys.stderr)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert res.stderr.split()[-2:] == ["False", "1"], res.stderr
    report = json.loads(res.stdout)
    assert [f["check"] for f in report["findings"] if not f["ok"]][:1] == ["serial adapters"]
    assert any(f["check"] == "I2C bus 250" and "cannot open /dev/i2c-250" in f["what"]
               for f in report["findings"])
