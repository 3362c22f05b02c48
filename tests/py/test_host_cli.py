"""The stilldeck host tool as an integrator runs it: its own process, a
clean environment, against a served emulator (stilldeck-emu serve, firmware
CANopen node 1 + MRU, over udp_multicast in another process), and its error
paths: bad arguments, no bus, any python-can interface, python-can's own
configuration, stilldeck.ini, no node, SDO abort, node in fault, the drive's
limits, Ctrl-C. Every --json output is validated against its schema in
docs/host-tool.md."""
import json
import signal
import subprocess
import time

import pytest

from host_helpers import HOME, PY, ROOT, Served, clean_env, free_port, sd, validate

pytestmark = pytest.mark.timeout(180)


def _fw_ready():
    try:
        from stilldeck_emu import fw, kernel
        _, lib = fw.load()
        kernel.load()
        return hasattr(lib, "sd_node_init")
    except Exception:
        return False


needs_fw = pytest.mark.skipif(not _fw_ready(), reason="firmware host library with the CANopen node not built")


@pytest.fixture(scope="module")
def served():
    """stilldeck-emu serve with node 1 on the bus (legs 2-6 held by direct calls)."""
    s = Served(nodes="1")
    yield s.port
    rc, out, err = s.stop()
    assert rc == 0, err
    assert json.loads(out)["gateway"]["from_outside"] > 0


def one_line_error(p, code, *needles):
    assert p.returncode == code, (p.returncode, p.stdout, p.stderr)
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("stilldeck: "), p.stderr
    for n in needles:
        assert n in p.stderr, (n, p.stderr)
    return lines[0]


# ---- no emulator needed -------------------------------------------------------

COMMANDS = ("scan", "nmt", "sdo", "state", "mode", "move", "tune", "monitor", "log", "plot", "version", "faults",
            "commission", "home", "params", "compensate")


def test_help_everywhere(capsys):
    from stilldeck.cli import main
    sd("--help", check=0)                        # the console entry point itself, once
    assert main(["--help"]) == 0
    top = capsys.readouterr().out
    assert all(c in top for c in COMMANDS) and "143 terminated" in top
    for argv in [[c, "--help"] for c in COMMANDS] + [["sdo", "read", "--help"], ["sdo", "write", "--help"], ["params", "save", "--help"], ["params", "load", "--help"]]:
        assert main(argv) == 0
        assert "usage: stilldeck " + " ".join(argv[:-1]) in capsys.readouterr().out


@pytest.mark.parametrize("args, msg", [
    (("state", "1", "flying"), "invalid choice"),
    (("monitor", "-n", "7-3"), "bad node range"),
    (("sdo", "read", "200", "0x6041"), "outside 1..127"),
    (("move", "1", "abc"), "not a number"),
    (("move", "1", "nan"), "must be finite"),
    (("move", "1", "inf"), "must be finite"),
    (("move", "1", "5", "--cycle-ms", "0.5"), "SYNC cycle 1..100 ms"),
    (("mode", "1", "200"), "-128..127"),
    (("compensate", "--cycle-ms", "-5"), "must be positive"),
    (("-i", "nosuch", "scan"), "invalid choice"),
    (("tune", "1", "--step", "0"), "not 0"),
    (("log", "x.asc", "--count", "-3"), "1..2147483647"),
    (("plot", "--live", "6064,,606C"), "bad object list"),
    (("plot", "--log", "a.asc", "--live", "6064"), "not allowed with"),
    (("--bus-kwargs", "no-equals", "scan"), "not KEY=VALUE"),
])
def test_bad_arguments_one_line_exit_2(args, msg):
    one_line_error(sd(*args), 2, msg, "--help")
    p = sd("--json", *args)
    assert p.returncode == 2
    assert validate(p.stdout, "error")["error"]["kind"] == "bad-argument"


def test_signed_values_are_values():
    """A leading minus sign is a value, not an option (then: no bus, exit 3)."""
    one_line_error(sd("move", "1", "-5.5"), 3, "no CAN bus configured")
    one_line_error(sd("sdo", "write", "1", "0x607D:1", "-90000"), 3)
    one_line_error(sd("tune", "1", "--step", "-1e0"), 3)
    p = subprocess.run([PY, "-m", "stilldeck_emu.cli", "ik", "--pose", "-8,12,-35,0,0,0", "--json"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert len(json.loads(p.stdout)["leg_lengths_mm"]) == 6


def test_nothing_configured_says_how_to_configure_a_bus():
    """No silent private virtual bus: an error naming every way to configure one."""
    line = one_line_error(sd("scan"), 3, "no CAN bus configured", "-i/--interface", "stilldeck.ini",
                          "CAN_INTERFACE", "~/.canrc")
    p = sd("--json", "sdo", "read", "1", "0x1000")
    assert validate(p.stdout, "error")["error"] == {"kind": "no-bus", "exit_code": 3, "message": line[18:]}
    p = sd("--version", check=0)                 # the host part needs no bus
    assert "stilldeck " in p.stdout and "no CAN bus configured" in p.stdout
    validate(sd("--json", "--version", check=0).stdout, "version")


@pytest.mark.parametrize("iface, channel, says", [
    ("socketcan", "vcan9", "cannot open CAN bus socketcan:vcan9"),
    ("slcan", "/nonexistent/ttyACM9", "cannot open CAN bus slcan:/nonexistent/ttyACM9"),
    ("slcan", "socket://127.0.0.1:9", "cannot open CAN bus slcan:socket://127.0.0.1:9"),
    ("pcan", "PCAN_USBBUS1", "cannot open CAN bus pcan:PCAN_USBBUS1"),
    ("kvaser", "0", "cannot open CAN bus kvaser:0"),
    ("socketcand", "can0", "cannot open CAN bus socketcand:can0"),
    ("gs_usb", "0", "cannot open CAN bus gs_usb:0"),
], ids=["kernel-can", "slcan-tty", "slcan-tcp", "pcan", "kvaser", "can-daemon", "gs_usb"])
def test_any_python_can_interface_is_accepted(iface, channel, says):
    """Accepted and passed to python-can (no "invalid choice"); here there is
    no such device, so: exit 3 with python-can's reason, one line. (The ids
    keep these out of the vcan guest's `pytest -k socketcan`.)"""
    extra = ["--bus-kwargs", "host=127.0.0.1", "port=9"] if iface == "socketcand" else []
    extra += ["--bus-kwargs", "sleep_after_open=0"] if iface == "slcan" else []
    one_line_error(sd("-i", iface, "-c", channel, "--timeout", "0.2", "sdo", "read", "1", "0x1000", *extra), 3, says)


def test_no_node_answering():
    port = free_port(47000, 2000)
    p = sd("--timeout", "0.2", "sdo", "read", "5", "0x1000", port=port)
    one_line_error(p, 4, "node 5 does not answer")
    one_line_error(sd("scan", "--time", "0.3", port=port), 4, "no node answered")
    p = sd("--json", "version", "-n", "3", "--timeout", "0.2", port=port, check=4, schema="version")
    assert json.loads(p.stdout)["error"]["kind"] == "no-node"


def test_config_file_checked_and_used(tmp_path):
    cfg = tmp_path / "sd.ini"
    cfg.write_text("[bus]\ninterface = socketcan\nchannel = vcan7\n")
    one_line_error(sd("--config", cfg, "scan"), 3, "socketcan:vcan7")
    one_line_error(sd("--config", tmp_path / "missing.ini", "scan"), 2, "not found")
    for text, needle in (("[bus]\ninterface = socketcan\nchanel = vcan7\n", "did you mean 'channel'"),
                         ("[buss]\ninterface = socketcan\n", "unknown section [buss]"),
                         ("[bus]\ninterface = udp_multicast\nhop_limt = 2\n", "did you mean 'hop_limit'"),
                         ("[bus]\ntimeout = -1\n", "[bus] timeout"),
                         ("[monitor]\nperod = 0.2\n", "did you mean 'period'"),
                         ("[monitor]\nperiod = -1\n", "[monitor] period"),
                         ("[move]\ncycle-ms = 0.5\n", "SYNC cycle 1..100 ms"),
                         ("[monitor]\npassive = maybe\n", "expected yes or no"),
                         ("[bus\n", "config file")):
        cfg.write_text(text)
        one_line_error(sd("--config", cfg, "monitor", "--count", "1"), 2, needle)
    # an interface's own keyword is passed through; a command section gives defaults
    port = free_port(47000, 2000)
    cfg.write_text(f"[bus]\ninterface = udp_multicast\nport = {port}\nhop_limit = 1\ntimeout = 0.2\n"
                   f"[scan]\ntime = 0.2\n")
    t0 = time.monotonic()
    one_line_error(sd("--config", cfg, "scan"), 4, f"port {port}", "within 0.2 s")
    assert time.monotonic() - t0 < 20


def test_log_suffix_checked():
    one_line_error(sd("log", "/tmp/x.txt", "--duration", "0.1"), 2, ".asc", ".trc")


def test_udp_multicast_hears_only_its_group(tmp_path):
    """Two benches on one machine, same port, groups .2 and .3: the tool's log
    of group .2 holds only group .2's frames (python-can alone would not)."""
    import can
    port = free_port(47000, 2000)
    log = tmp_path / "g2.log"
    rec = subprocess.Popen([PY, "-m", "stilldeck.cli", "-i", "udp_multicast", "-c", "239.74.163.2", "--port", str(port),
                            "log", str(log), "--duration", "4"], cwd=ROOT, env=clean_env(HOME),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not log.exists() and rec.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)                 # the writer opens its file once the bus is open
    time.sleep(0.2)
    with can.Bus(interface="udp_multicast", channel="239.74.163.3", port=port) as other, \
            can.Bus(interface="udp_multicast", channel="239.74.163.2", port=port) as ours:
        for k in range(5):
            other.send(can.Message(arbitration_id=0x123, data=[k], is_extended_id=False))
            ours.send(can.Message(arbitration_id=0x321, data=[k], is_extended_id=False))
            time.sleep(0.05)
    out, err = rec.communicate(timeout=30)
    assert rec.returncode == 0, err
    ids = [m.arbitration_id for m in can.LogReader(str(log))]
    assert ids and set(ids) == {0x321}, ids


# ---- against the served emulator ---------------------------------------------------

@needs_fw
def test_scan_finds_drive_and_mru(served):
    p = sd("--json", "scan", "--time", "0.6", port=served, check=0, schema="scan")
    nodes = {r["node"]: r for r in json.loads(p.stdout)["nodes"]}
    assert nodes[1]["device_type"] == 0x00020192 and nodes[1]["name"] == "StillDeck leg drive"
    assert nodes[0x30]["nmt"] == "OPERATIONAL" and "MRU" in nodes[0x30]["name"]
    assert "0x00020192" in sd("scan", "--time", "0.6", port=served, check=0).stdout


@needs_fw
def test_python_can_configuration_is_honoured(served, tmp_path):
    """Environment (CAN_INTERFACE, CAN_CONFIG) and python-can's ~/.canrc,
    with the command line above both."""
    env = clean_env(tmp_path, CAN_INTERFACE="udp_multicast", CAN_CONFIG=json.dumps({"port": served}))
    p = sd("--json", "sdo", "read", "1", "0x1000", env=env, check=0, schema="sdo")
    assert json.loads(p.stdout)["value"] == 0x00020192
    (tmp_path / ".canrc").write_text(f"[default]\ninterface = udp_multicast\nchannel = 239.74.163.2\nport = {served}\n")
    p = sd("sdo", "read", "1", "Statusword", env=clean_env(tmp_path), check=0)
    assert "0x6041:0 Statusword" in p.stdout
    # the command line wins over the environment, the environment over the file
    env = clean_env(tmp_path, CAN_INTERFACE="socketcan", CAN_CHANNEL="vcan9")
    one_line_error(sd("sdo", "read", "1", "0x1000", env=env), 3, "socketcan:vcan9")
    sd("-i", "udp_multicast", "-c", "239.74.163.2", "sdo", "read", "1", "0x1000", env=env, check=0)
    env = clean_env(tmp_path, CAN_CONFIG="{not json")
    one_line_error(sd("sdo", "read", "1", "0x1000", env=env), 2, "python-can configuration")


@needs_fw
def test_sdo_read_write_by_index_and_name(served):
    p = sd("--json", "sdo", "read", "1", "Statusword", port=served, check=0, schema="sdo")
    d = json.loads(p.stdout)
    assert d["index"] == 0x6041 and d["name"] == "Statusword" and d["type"] == "u16"
    sd("--json", "sdo", "write", "1", "0x1017:0", "250", port=served, check=0, schema="sdo")
    p = sd("--json", "sdo", "read", "1", "Producer heartbeat time", port=served, check=0, schema="sdo")
    assert json.loads(p.stdout)["value"] == 250
    sd("sdo", "write", "1", "0x1017", "0", "--type", "u16", port=served, check=0)
    p = sd("sdo", "read", "1", "0x1008", port=served, check=0)
    assert "StillDeck leg drive" in p.stdout          # segmented upload
    # a signed value written and read back as it is
    sd("sdo", "write", "1", "0x607D:1", "-90000", port=served, check=0)
    p = sd("--json", "sdo", "read", "1", "0x607D:1", port=served, check=0, schema="sdo")
    assert json.loads(p.stdout)["value"] == -90000
    sd("sdo", "write", "1", "0x607D:1", "-98000", port=served, check=0)


@needs_fw
@pytest.mark.parametrize("args, code, meaning", [
    (("sdo", "write", "1", "0x6041:0", "5", "--type", "u16"), 0x06010002, "read-only"),
    (("sdo", "read", "1", "0x7000"), 0x06020000, "does not exist"),
    (("sdo", "read", "1", "0x1018:9"), 0x06090011, "sub-index does not exist"),
])
def test_sdo_abort_code_and_meaning(served, args, code, meaning):
    one_line_error(sd(*args, port=served), 6, f"0x{code:08X}", meaning)
    p = sd("--json", *args, port=served, check=6, schema="error")
    e = json.loads(p.stdout)["error"]
    assert e["abort_code"] == code and e["node"] == 1 and e["kind"] == "sdo-abort"


@needs_fw
def test_unknown_eds_name(served):
    one_line_error(sd("sdo", "read", "1", "Statuswort", port=served), 2, "no object named")


@needs_fw
def test_version_reads_each_drive(served):
    p = sd("--json", "version", "-n", "1-2", "--timeout", "0.3", port=served, check=0, schema="version")
    d = json.loads(p.stdout)
    assert d["drives"][0]["software_version"].startswith("StillDeck firmware")
    assert d["drives"][1]["software_version"] is None and "does not answer" in d["drives"][1]["note"]
    assert d["host"]["python_can"] and d["host"]["stilldeck"]
    p = sd("--version", "--timeout", "0.3", port=served, check=0)
    assert "node 1: StillDeck firmware" in p.stdout and "node 2: no answer" in p.stdout


@needs_fw
def test_state_mode_move_monitor_and_fault_cycle(served, tmp_path):
    port = served
    p = sd("--json", "mode", "1", "csp", port=port, check=0, schema="mode")
    assert json.loads(p.stdout)["mode"] == 8
    one_line_error(sd("move", "1", "5", port=port), 1, "not OPERATION ENABLED")
    p = sd("--json", "state", "1", "enabled", port=port, check=0, schema="state")
    assert json.loads(p.stdout)["to"] == "OPERATION ENABLED"
    log = tmp_path / "move.asc"
    logger = subprocess.Popen([PY, "-m", "stilldeck.cli", "-i", "udp_multicast", "--port", str(port), "--json", "log",
                               str(log), "--duration", "4"], cwd=ROOT, stdout=subprocess.PIPE, text=True,
                              env=clean_env(HOME))
    time.sleep(0.8)
    p = sd("--json", "move", "1", "6", "--speed", "40", port=port, check=0, schema="move")
    d = json.loads(p.stdout)
    assert abs(d["actual_um"] - 6000) < 100, d
    p = sd("--json", "monitor", "-n", "1", "--count", "2", "--period", "0.2", port=port, check=0, schema="monitor")
    rows = [json.loads(line)["legs"][0] for line in p.stdout.splitlines()]
    assert rows[-1]["state"] == "OPERATION ENABLED" and abs(rows[-1]["position_um"] - 6000) < 100
    assert "OPERATION ENABLED" in sd("monitor", "-n", "1", "--count", "1", port=port, check=0).stdout
    out, _ = logger.communicate(timeout=30)
    assert logger.returncode == 0 and validate(out, "log")["frames"] > 100
    png = tmp_path / "move.png"
    p = sd("--json", "plot", "--log", log, "-n", "1", "-o", png, check=0, schema="plot")
    assert png.stat().st_size > 1000 and json.loads(p.stdout)["frames"] > 100
    # beyond the drive's own limit (0x607D, set while disabled): refused before anything else
    one_line_error(sd("move", "1", "150", port=port), 2, "-98.000..98.000 mm (0x607D)")
    sd("state", "1", "disabled", port=port, check=0)
    sd("sdo", "write", "1", "0x607D:2", "50000", port=port, check=0)
    one_line_error(sd("move", "1", "60", port=port), 2, "outside node 1's software position limits",
                   "-98.000..50.000 mm (0x607D)")
    sd("sdo", "write", "1", "0x607D:2", "98000", port=port, check=0)
    pos = json.loads(sd("--json", "sdo", "read", "1", "0x6064", port=port, check=0).stdout)["value"]
    assert abs(pos - 6000) < 100                  # it did not move
    # provoke a following-error fault: 1 um window, 1 ms time, a fast move
    sd("sdo", "write", "1", "Following error window", "1", port=port, check=0)
    sd("sdo", "write", "1", "0x6066", "1", "--type", "u16", port=port, check=0)
    p = sd("state", "1", "enabled", port=port)     # a 1 um window may trip at once
    assert p.returncode in (0, 5), p.stderr
    p = sd("move", "1", "-30", "--speed", "200", port=port)
    assert p.returncode == 5 and "following error" in p.stderr, p.stderr
    p = sd("--json", "faults", "1", port=port, check=0, schema="faults")
    f = json.loads(p.stdout)["nodes"][0]
    assert f["state"] == "FAULT" and f["error_code"] == 0x8611 and f["faults"] & 8
    assert "following error" in f["fault_names"] and all(isinstance(h, int) for h in f["history"])
    p = sd("--json", "state", "1", "enabled", port=port, schema="state")
    assert p.returncode in (0, 5)        # may re-trip at once with the 1 um window
    sd("state", "1", "disabled", port=port)
    sd("faults", "1", "--reset", port=port)
    sd("sdo", "write", "1", "Following error window", "50000", port=port, check=0)
    sd("sdo", "write", "1", "0x6066", "100", "--type", "u16", port=port, check=0)
    p = sd("--json", "faults", "1", "--reset", port=port, check=0, schema="faults")
    assert json.loads(p.stdout)["nodes"][0]["after_reset"] == "SWITCH ON DISABLED"
    p = sd("--json", "nmt", "preop", "-n", "1", port=port, check=0, schema="nmt")
    assert json.loads(p.stdout) == {"command": "preop", "command_specifier": 0x80, "nodes": [1], "broadcast": False}


@needs_fw
def test_quick_stop_ends_where_0x605A_says(served):
    port = served
    sd("mode", "1", "csp", port=port, check=0)
    for option, want in ((2, "SWITCH ON DISABLED"), (6, "QUICK STOP ACTIVE"), (0, "SWITCH ON DISABLED")):
        sd("sdo", "write", "1", "0x605A", option, port=port, check=0)
        sd("state", "1", "enabled", port=port, check=0)
        p = sd("--json", "state", "1", "quick-stop", port=port, check=0, schema="state")
        d = json.loads(p.stdout)
        assert (d["from"], d["to"], d["quick_stop_option"]) == ("OPERATION ENABLED", want, option), d
        sd("state", "1", "disabled", port=port, check=0)
    sd("sdo", "write", "1", "0x605A", "2", port=port, check=0)
    # from SWITCHED ON a quick stop is transition 10 (never an enable to stop)
    sd("state", "1", "switched-on", port=port, check=0)
    p = sd("--json", "state", "1", "quick-stop", port=port, check=0)
    assert json.loads(p.stdout)["to"] == "SWITCH ON DISABLED"


@needs_fw
def test_tune_step_response(served, tmp_path):
    port = served
    png = tmp_path / "tune.png"
    sd("mode", "1", "csp", port=port, check=0)
    sd("state", "1", "enabled", port=port, check=0)
    sd("state", "1", "disabled", port=port, check=0)
    sd("sdo", "write", "1", "Following error window", "20000", port=port, check=0)
    sd("state", "1", "enabled", port=port, check=0)
    one_line_error(sd("tune", "1", "--step", "25", "-o", png, port=port), 2, "following-error window 20 mm")
    one_line_error(sd("tune", "1", "-o", tmp_path / "no" / "t.png", port=port), 2, "does not exist")
    assert not png.exists()
    start = json.loads(sd("--json", "sdo", "read", "1", "0x6064", port=port, check=0).stdout)["value"]
    p = sd("--json", "tune", "1", "--step", "2", "--hold", "0.8", "-o", png, port=port, check=0, schema="tune")
    d = json.loads(p.stdout)
    assert d["step_um"] == 2000 and d["samples"] > 100 and png.stat().st_size > 1000
    assert d["rise_time_ms"] is not None and 0 < d["rise_time_ms"] < 200, d
    assert d["settling_time_ms"] is not None and abs(d["steady_state_error_um"]) < 100, d
    end = json.loads(sd("--json", "sdo", "read", "1", "0x6064", port=port, check=0).stdout)["value"]
    assert abs(end - start) < 150                   # back where it started
    sd("state", "1", "disabled", port=port, check=0)


@needs_fw
def test_live_plot_of_the_mru_and_of_objects(served, tmp_path):
    png = tmp_path / "live.png"
    p = sd("--json", "plot", "--duration", "1.5", "--refresh", "0.5", "-o", png, port=served, check=0, schema="plot")
    assert json.loads(p.stdout)["frames"] > 200            # MRU at 200 Hz + heartbeats
    assert png.stat().st_size > 1000
    png2 = tmp_path / "objects.png"
    p = sd("--json", "plot", "--live", "6064,606C,Statusword", "-n", "1", "--duration", "1", "--refresh", "0.4",
           "-o", png2, port=served, check=0, schema="plot")
    d = json.loads(p.stdout)
    assert [o["index"] for o in d["objects"]] == [0x6064, 0x606C, 0x6041] and d["samples"] >= 5
    assert png2.stat().st_size > 1000
    one_line_error(sd("plot", "--live", "0x1008", "-n", "1", "-o", png2, port=served), 2, "not a number")


def _has_socket(pid):
    import os
    try:
        return any(os.readlink(f"/proc/{pid}/fd/{fd}").startswith("socket:") for fd in os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return False


@needs_fw
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_exit_codes(served, tmp_path, sig, code):
    """Ctrl-C (and SIGTERM): exit 130 (143) for every command that runs until
    stopped; a log is complete and readable afterwards."""
    import can
    log = tmp_path / "int.blf"
    for argv in (["log", str(log)], ["monitor", "-n", "1", "--period", "0.2"], ["scan", "--time", "30"],
                 ["plot", "--duration", "30", "-o", str(tmp_path / "p.png")]):
        p = subprocess.Popen([PY, "-m", "stilldeck.cli", "-i", "udp_multicast", "--port", str(served), "--json"] + argv,
                             cwd=ROOT, env=clean_env(HOME), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # signal it once it runs (Python's start-up takes seconds on a loaded machine)
        deadline = time.monotonic() + 60
        if argv[0] == "log":
            while not log.exists() and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(1.5)
        elif argv[0] == "monitor":
            p.stdout.readline()
        else:                             # its bus is open: main() runs (and has its SIGTERM handler)
            while not _has_socket(p.pid) and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(1.0)
        p.send_signal(sig)
        out, err = p.communicate(timeout=30)
        assert p.returncode == code, (argv, p.returncode, err)
        assert err.strip().splitlines()[-1] in ("stilldeck: interrupted", "stilldeck: terminated"), err
        if argv[0] == "log":
            d = validate(out, "log")
            assert d["interrupted"] and d["frames"] == len(list(can.LogReader(str(log)))) > 100


@needs_fw
def test_compensate_json_and_its_errors(served):
    """The master on the one served leg: its summary and its error objects
    follow the same convention (main() applies it to every command)."""
    sd("state", "1", "disabled", port=served, check=0)
    p = sd("--json", "compensate", "-n", "1", "--duration", "0.5", "--ramp-s", "0.3", "--settle-s", "0.2",
           "--max-s", "20", port=served, check=0, schema="compensate")
    assert json.loads(p.stdout)["state"] == "done"
    p = sd("--json", "--timeout", "0.2", "compensate", "-n", "2", "--duration", "0.5", port=served, check=4,
           schema="compensate")                 # the summary, with what failed in it
    out = json.loads(p.stdout)
    assert out["state"] == "fault" and out["error_kind"] == "no-node" and "node(s) 2" in out["error"]
