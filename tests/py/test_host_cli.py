"""The stilldeck host tool against a served emulator (stilldeck-emu serve,
firmware CANopen node 1 + MRU, over udp_multicast in another process), and
its error paths: bad arguments, no bus, no node, SDO abort, node in fault."""
import json
import os
import random
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.timeout(120)

PY = sys.executable
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _fw_ready():
    try:
        from stilldeck_emu import fw, kernel
        _, lib = fw.load()
        kernel.load()
        return hasattr(lib, "sd_node_init")
    except Exception:
        return False


needs_fw = pytest.mark.skipif(not _fw_ready(), reason="firmware host library with the CANopen node not built")


def sd(*args, port=None, timeout=30, check=None):
    cmd = [PY, "-m", "stilldeck.cli"]
    if port is not None:
        cmd += ["-i", "udp_multicast", "--port", str(port)]
    p = subprocess.run(cmd + list(args), capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    if check is not None:
        assert p.returncode == check, (args, p.returncode, p.stdout, p.stderr)
    return p


@pytest.fixture(scope="module")
def served():
    """stilldeck-emu serve with node 1 on the bus (legs 2-6 held by direct calls)."""
    port = 44000 + random.randrange(3000)
    proc = subprocess.Popen([PY, "-m", "stilldeck_emu.cli", "serve", "-i", "udp_multicast", "--port", str(port),
                             "--nodes", "1", "--duration", "100", "--quiet", "--scenario", "irregular"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    # ready when node 1 answers an SDO (not after a fixed sleep: the machine may be loaded)
    deadline = time.monotonic() + 60
    while True:
        if proc.poll() is not None:
            pytest.fail("serve died: " + proc.stderr.read())
        if sd("sdo", "read", "1", "0x1000", port=port).returncode == 0:
            break
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("serve did not answer within 60 s")
        time.sleep(0.2)
    yield port
    proc.terminate()
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    summary = json.loads(out)
    assert summary["gateway"]["from_outside"] > 0


# ---- no emulator needed -------------------------------------------------------

def test_help_everywhere(capsys):
    from stilldeck.cli import main
    sd("--help", check=0)                        # the console entry point itself, once
    cmds = ("scan", "nmt", "sdo", "state", "mode", "move", "monitor", "log", "plot", "faults", "compensate")
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    top = capsys.readouterr().out
    assert e.value.code == 0 and all(c in top for c in cmds)
    for argv in [[c, "--help"] for c in cmds] + [["sdo", "read", "--help"], ["sdo", "write", "--help"]]:
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 0
        assert "usage: stilldeck " + " ".join(argv[:-1]) in capsys.readouterr().out


@pytest.mark.parametrize("args, msg", [
    (("state", "1", "flying"), "invalid choice"),
    (("monitor", "-n", "7-3"), "bad node list"),
    (("sdo", "read", "200", "0x6041"), "outside 1..127"),
    (("move", "1", "abc"), "invalid float"),
    (("compensate", "--cycle-ms", "-5"), "must be positive"),
    (("-i", "pcan", "scan"), "invalid choice"),
])
def test_bad_arguments_exit_2(args, msg):
    p = sd(*args, check=2)
    assert msg in p.stderr


def test_no_bus_is_a_clear_error():
    p = sd("-i", "socketcan", "-c", "vcan9", "scan", check=3)
    assert "cannot open CAN bus socketcan:vcan9" in p.stderr


def test_no_node_answering():
    port = 47000 + random.randrange(2000)
    p = sd("--timeout", "0.2", "sdo", "read", "5", "0x1000", port=port, check=4)
    assert "node 5 does not answer" in p.stderr
    p = sd("scan", "--time", "0.3", port=port, check=4)
    assert "no node answered" in p.stderr


def test_config_file_and_bad_config(tmp_path):
    cfg = tmp_path / "sd.ini"
    cfg.write_text("[bus]\ninterface = socketcan\nchannel = vcan7\n")
    p = sd("--config", str(cfg), "scan", check=3)
    assert "socketcan:vcan7" in p.stderr
    p = sd("--config", str(tmp_path / "missing.ini"), "scan", check=2)
    assert "not found" in p.stderr


def test_log_suffix_checked():
    p = sd("log", "/tmp/x.txt", "--duration", "0.1", check=2)
    assert ".asc" in p.stderr


# ---- against the served emulator ---------------------------------------------------

@needs_fw
def test_scan_finds_drive_and_mru(served):
    p = sd("--json", "scan", "--time", "0.6", port=served, check=0)
    nodes = {r["node"]: r for r in json.loads(p.stdout)["nodes"]}
    assert nodes[1]["device_type"] == "0x00020192" and nodes[1]["name"] == "StillDeck leg drive"
    assert nodes[0x30]["nmt"] == "OPERATIONAL" and "MRU" in nodes[0x30]["name"]


@needs_fw
def test_sdo_read_write_by_index_and_name(served):
    p = sd("--json", "sdo", "read", "1", "Statusword", port=served, check=0)
    d = json.loads(p.stdout)
    assert d["index"] == 0x6041 and d["name"] == "Statusword"
    p = sd("sdo", "write", "1", "0x1017:0", "250", port=served, check=0)
    p = sd("--json", "sdo", "read", "1", "Producer heartbeat time", port=served, check=0)
    assert json.loads(p.stdout)["value"] == 250
    sd("sdo", "write", "1", "0x1017", "0", "--type", "u16", port=served, check=0)
    p = sd("sdo", "read", "1", "0x1008", port=served, check=0)
    assert "StillDeck leg drive" in p.stdout          # segmented upload


@needs_fw
@pytest.mark.parametrize("args, code, meaning", [
    (("sdo", "write", "1", "0x6041:0", "5", "--type", "u16"), "0x06010002", "read-only"),
    (("sdo", "read", "1", "0x7000"), "0x06020000", "does not exist"),
    (("sdo", "read", "1", "0x1018:9"), "0x06090011", "sub-index does not exist"),
])
def test_sdo_abort_code_and_meaning(served, args, code, meaning):
    p = sd(*args, port=served, check=6)
    assert code in p.stderr and meaning in p.stderr


@needs_fw
def test_unknown_eds_name(served):
    p = sd("sdo", "read", "1", "Statuswort", port=served, check=2)
    assert "no object named" in p.stderr


@needs_fw
def test_state_mode_move_monitor_and_fault_cycle(served, tmp_path):
    port = served
    p = sd("mode", "1", "csp", port=port, check=0)
    assert "mode 8" in p.stdout
    p = sd("move", "1", "5", port=port, check=1)           # not enabled yet: clear message
    assert "not OPERATION ENABLED" in p.stderr
    p = sd("state", "1", "enabled", port=port, check=0)
    assert "-> OPERATION ENABLED" in p.stdout
    log = tmp_path / "move.asc"
    logger = subprocess.Popen([PY, "-m", "stilldeck.cli", "-i", "udp_multicast", "--port", str(port), "log",
                               str(log), "--duration", "4"], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    time.sleep(0.8)
    p = sd("--json", "move", "1", "6", "--speed", "40", port=port, check=0)
    d = json.loads(p.stdout)
    assert abs(d["actual_um"] - 6000) < 100, d
    p = sd("--json", "monitor", "-n", "1", "--count", "2", "--period", "0.2", port=port, check=0)
    rows = [json.loads(line)["legs"][0] for line in p.stdout.splitlines()]
    assert rows[-1]["state"] == "OPERATION ENABLED" and abs(rows[-1]["position_mm"] - 6.0) < 0.1
    out, _ = logger.communicate(timeout=30)
    assert logger.returncode == 0 and log.stat().st_size > 0
    png = tmp_path / "move.png"
    p = sd("plot", "--log", str(log), "-n", "1", "-o", str(png), check=0)
    assert png.stat().st_size > 1000
    # provoke a following-error fault: 1 um window, 1 ms time, a fast move
    sd("state", "1", "disabled", port=port, check=0)
    sd("sdo", "write", "1", "Following error window", "1", port=port, check=0)
    sd("sdo", "write", "1", "0x6066", "1", "--type", "u16", port=port, check=0)
    p = sd("state", "1", "enabled", port=port)     # a 1 um window may trip at once
    assert p.returncode in (0, 5), p.stderr
    p = sd("move", "1", "-30", "--speed", "200", port=port, check=5)
    assert "following error" in p.stderr
    p = sd("--json", "faults", "1", port=port, check=0)
    f = json.loads(p.stdout)["nodes"][0]
    assert f["state"] == "FAULT" and f["error_code"] == 0x8611 and f["faults"] & 8
    p = sd("state", "1", "enabled", port=port)
    assert p.returncode in (0, 5)        # may re-trip at once with the 10 um window
    sd("state", "1", "disabled", port=port)
    sd("faults", "1", "--reset", port=port)
    sd("sdo", "write", "1", "Following error window", "50000", port=port, check=0)
    sd("sdo", "write", "1", "0x6066", "100", "--type", "u16", port=port, check=0)
    p = sd("--json", "faults", "1", "--reset", port=port, check=0)
    assert json.loads(p.stdout)["nodes"][0]["after_reset"] == "SWITCH ON DISABLED"
    sd("nmt", "preop", "-n", "1", port=port, check=0)


@needs_fw
def test_live_plot_of_the_mru(served, tmp_path):
    png = tmp_path / "live.png"
    p = sd("--json", "plot", "--duration", "1.5", "--refresh", "0.5", "-o", str(png), port=served, check=0)
    assert json.loads(p.stdout)["frames"] > 200            # MRU at 200 Hz + heartbeats
    assert png.stat().st_size > 1000
