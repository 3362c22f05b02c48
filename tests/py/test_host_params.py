"""`stilldeck params save/load` (DCF and JSON) and a real-time `stilldeck
commission` against `stilldeck-emu serve` over udp_multicast, as a user runs
them (own processes); every --json output validated against its schema."""
import json

import pytest

from host_helpers import Served, sd, validate
from test_host_cli import one_line_error


@pytest.fixture(scope="module")
def two():
    s = Served(nodes="1,2")
    yield s.port
    s.stop()


def test_params_save_load_dcf_and_json(two, tmp_path):
    port = two
    dcf = str(tmp_path / "leg{node}.dcf")
    js = str(tmp_path / "legs.json")
    p = sd("--json", "params", "save", dcf, "-n", "1-2", port=port, check=0, schema="params")
    out = json.loads(p.stdout)
    assert [n["node"] for n in out["nodes"]] == [1, 2] and out["nodes"][0]["objects"] > 100
    text = (tmp_path / "leg1.dcf").read_text()
    assert "[DeviceComissioning]" in text and "ParameterValue=$NODEID+0x80" in text   # 0x1014 stays node-relative
    assert "ParameterValue=-98000" in text                                         # 0x607D:1, negative
    sd("params", "save", js, "-n", "1-2", port=port, check=0)
    doc = json.loads((tmp_path / "legs.json").read_text())
    assert doc["format"] == "stilldeck-params" and len(doc["nodes"]) == 2
    # change two objects, load the DCF back: exactly those two written, named
    sd("sdo", "write", "1", "0x2001:1", "14000000", port=port, check=0)
    sd("sdo", "write", "1", "0x607D:1", "-97000", port=port, check=0)
    p = sd("--json", "params", "load", str(tmp_path / "leg1.dcf"), "-n", "1", port=port, check=0, schema="params")
    ch = json.loads(p.stdout)["nodes"][0]["changed"]
    assert sorted((c["index"], c["subindex"], c["old"], c["new"]) for c in ch) == [
        (0x2001, 1, 14000000, 14745600), (0x607D, 1, -97000, -98000)]
    # leg 1's file onto leg 2: node-relative COB-IDs resolve for node 2 (only the BP seed differs)
    p = sd("--json", "params", "load", str(tmp_path / "leg1.dcf"), "-n", "2", port=port, check=0, schema="params")
    assert [(c["index"], c["subindex"]) for c in json.loads(p.stdout)["nodes"][0]["changed"]] == [(0x2002, 6)]
    assert sd("sdo", "read", "2", "0x1014", "--json", port=port, check=0).stdout.count('"value": 130') == 1

    def variant(name, edit):
        d = json.loads(json.dumps(doc))
        edit(d["nodes"][0])
        f = tmp_path / name
        f.write_text(json.dumps(d))
        return str(f)

    def obj(node, i, s):
        return next(o for o in node["objects"] if (o["index"], o["subindex"]) == (i, s))

    other = variant("fw.json", lambda n: n["device"].update(software_version="StillDeck firmware 0.0.9"))
    one_line_error(sd("params", "load", other, "-n", "1", port=port), 2, "for another device or firmware",
                   "software version 0x100A")
    bad = variant("range.json", lambda n: obj(n, 0x2004, 1).update(value=10))
    one_line_error(sd("params", "load", bad, "-n", "1", port=port), 2, "0x2004:1 (Loop rates.current_hz) = 10 is "
                   "outside 1000..100000")
    # in range for the EDS, refused by the drive (i_limit above the ADC full scale): named, the earlier
    # change rolled back, nothing left half-applied
    def two_changes(n):
        obj(n, 0x2001, 2).update(value=2000000)
        obj(n, 0x2005, 1).update(value=10 ** 9)
    rej = variant("reject.json", two_changes)
    p = sd("--json", "params", "load", rej, "-n", "1", port=port, check=6, schema="params")
    line = one_line_error(p, 6, "0x2005:1 (Limits and protections.i_limit_ma) = 1000000000 refused by the drive",
                          "applied before it: 0x2001:2", "rolled back")
    assert validate(p.stdout, "error")["error"]["message"] == line[len("stilldeck: error: "):]
    assert json.loads(sd("--json", "sdo", "read", "1", "0x2001:2", port=port, check=0).stdout)["value"] == 2457600
    one_line_error(sd("params", "save", str(tmp_path / "x.dcf"), "-n", "1-2", port=port), 2, "{node}")
    one_line_error(sd("params", "load", str(tmp_path / "nothere.dcf"), port=port), 2, "no such file")
    # the power stage on: refused before anything is written
    sd("state", "1", "enabled", port=port, check=0)
    one_line_error(sd("params", "load", js, "-n", "1", port=port), 1, "power stage on")
    sd("state", "1", "ready", port=port, check=0)


@pytest.mark.timeout(600)
def test_commission_in_real_time_over_udp_multicast():
    """serve's non-ideal plant, node 1: calibration and alignment through the
    real bus interface (method 37: no homing motion)."""
    s = Served(nodes="1", extra=("--plant", "nonideal"))
    try:
        p = sd("--json", "commission", "-n", "1", "--home-method", "37", "--timeout", "3",
               port=s.port, check=0, schema="commission")
        r = json.loads(p.stdout)
        n = r["nodes"][0]
        assert r["ok"] and not r["saved"] and n["ok"] and n["stopped_safe"] and n["homings"] == 1
        assert 0 <= n["elec_offset_counts"] % 3277 < 3277 and abs(n["current_zero_a_counts"]) < 61
        assert json.loads(sd("--json", "sdo", "read", "1", "0x2011:5", port=s.port, check=0).stdout)["value"] == 1
        # a drive running under another master is refused, not stopped
        sd("state", "1", "enabled", port=s.port, check=0)
        one_line_error(sd("commission", "-n", "1", port=s.port), 1, "node 1 is OPERATION ENABLED: another master")
        assert "OPERATION ENABLED" in sd("state", "1", port=s.port, check=0).stdout
    finally:
        s.stop()
