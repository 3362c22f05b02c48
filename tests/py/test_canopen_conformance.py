"""CANopen conformance of the drive node through the host library.

python-canopen is the master on a python-can `virtual` bus; a bridge thread
moves frames between that bus and the node (sd_node_rx / sd_node_tx_pop),
calls sd_node_process with the elapsed time and ticks the node's drive at
20 kHz against a tiny motor model, so CSP targets really move the leg.

The motor model: ideal current loop (torque = Kt * iq_ref of the drive's speed
loop) on the motor inertia the core's speed PI is tuned for, viscous damping,
no load; the shaft angle feeds the encoder. Phase currents read 0 A and the DC
bus a healthy 310 V (or an over-voltage when a test asks for a fault).
"""
import pathlib
import threading
import time
import uuid
import zlib

import pytest

can = pytest.importorskip("can")
canopen = pytest.importorskip("canopen")
cantools = pytest.importorskip("cantools")

from stilldeck_emu import fw  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
EDS = ROOT / "docs" / "canopen" / "stilldeck.eds"
DBC = ROOT / "docs" / "canopen" / "stilldeck.dbc"
NODE_ID = 3

TWO_PI = 6.283185307179586


class MotorModel:
    """One cylinder: J dw/dt = Kt iq_ref - B w (ideal current loop), encoder from the angle."""

    def __init__(self, cpr):
        self.kt = 1.37          # N m / A (iq_max 10 A <-> 13.7 N m, the core's default config)
        self.j = 1.56e-4        # kg m^2: the inertia the default speed PI is tuned on
        self.b = 2e-4           # N m s
        self.cpr = cpr
        self.theta = 0.0
        self.omega = 0.0

    def step(self, iq_ref_ma, dt):
        self.omega += (self.kt * iq_ref_ma * 1e-3 - self.b * self.omega) / self.j * dt
        self.theta += self.omega * dt

    def enc(self):
        return int(round(self.theta / TWO_PI * self.cpr)) & 0xFFFFFFFF


class Bridge:
    """The drive node on a virtual CAN bus, advanced in real time by a thread."""

    TICK_HZ = 20000

    def __init__(self, channel, node_id=NODE_ID):
        self.ffi, self.lib = fw.load()
        ffi, lib = self.ffi, self.lib
        self._mem = ffi.new("uint64_t[]", lib.sd_node_size() // 8 + 1)
        self.node = ffi.cast("sd_node_t *", self._mem)
        self.cfg = ffi.new("sd_drive_config_t *")
        lib.sd_drive_default_config(self.cfg)
        fw.ideal_plant_config(self.cfg)   # the motor model needs no commissioning (no angle, no brake)
        # the motor model turns iq_ref into torque with no electrical side (the ADC reads 0 A):
        # voltage without current is what the encoder plausibility rules trip on
        # (firmware/core/encplaus.h; tests/unit/core/test_encplaus.c has them)
        self.cfg.enc_emf_window_mv = 0
        self.cfg.enc_jump_counts = 0
        self.motor = MotorModel(self.cfg.encoder_cpr)
        self.vbus_adc = 2822          # 310 V of 450 V full scale
        self.node_id = node_id
        self.bus = can.Bus(interface="virtual", channel=channel)
        self._tin = ffi.new("sd_tick_in_t *")
        self._tout = ffi.new("sd_tick_out_t *")
        self._sig = ffi.new("sd_signals_t *")
        self._rx = ffi.new("sd_can_frame_t *")
        self._tx = ffi.new("sd_can_frame_t *")
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._thread = None
        self.error = None

    def start(self):
        assert self.lib.sd_node_init(self.node, self.node_id, self.cfg) == 0
        self.drive = self.lib.sd_node_drive(self.node)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def stop(self):
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5)
        self.bus.shutdown()

    def signals(self):
        with self._lock:
            self.lib.sd_drive_signals(self.drive, self._sig)
            return {k: getattr(self._sig, k) for k in ("pos_ref_um", "pos_act_um", "vel_act_um_s",
                                                       "faults", "enabled", "mode")}

    def _ticks(self, n):
        lib, tin, tout, sig = self.lib, self._tin, self._tout, self._sig
        tin.adc_ia = tin.adc_ib = 2048
        tin.adc_vbus = self.vbus_adc
        dt4 = 4.0 / self.TICK_HZ
        for i in range(n):
            if i % 4 == 0:                    # the speed loop's rate is enough for the mechanics
                lib.sd_drive_signals(self.drive, sig)
                self.motor.step(sig.iq_ref_ma if sig.enabled else 0, dt4)
                tin.enc_count = self.motor.enc()
            lib.sd_drive_tick(self.drive, tin, tout)

    def pause(self):
        """Stop advancing in real time; the test then drives time with step()."""
        self._paused.set()
        with self._lock:          # the thread has left its pass when this returns
            pass

    def resume(self):
        self._paused.clear()

    def step(self, dt_us, chunk_us=500):
        """Advance the node and the motor by dt_us of drive time, exchanging frames
        in chunk_us pieces: wall-clock independent, so load cannot reorder time."""
        for _ in range(dt_us // chunk_us):
            with self._lock:
                self._pump(self.bus.recv(timeout=0), chunk_us)

    def _run(self):
        last = time.monotonic()
        try:
            while not self._stop.is_set():
                if self._paused.is_set():       # step() owns time and the bus now
                    time.sleep(0.001)
                    last = time.monotonic()
                    continue
                msg = self.bus.recv(timeout=0.0005)
                with self._lock:
                    now = time.monotonic()
                    dt_us = int((now - last) * 1e6)
                    if dt_us >= 500:
                        last = now
                        dt_us = min(dt_us, 5000)   # a stalled host is a pause, not a jump
                    else:
                        dt_us = 0
                    self._pump(msg, dt_us)
        except Exception as exc:  # pragma: no cover - surfaced by the fixture
            self.error = exc
            raise

    def _pump(self, msg, dt_us):
        """Hand received frames to the node, tick the drive for dt_us, send what the node sends."""
        lib, node = self.lib, self.node
        while msg is not None:
            f = self._rx
            f.id = msg.arbitration_id
            f.dlc = msg.dlc
            f.rtr = 1 if msg.is_remote_frame else 0
            for i in range(8):
                f.data[i] = msg.data[i] if i < len(msg.data) else 0
            if not lib.sd_node_rx(node, f):     # ring full: let the node catch up
                lib.sd_node_process(node, 0)
                lib.sd_node_rx(node, f)
            msg = self.bus.recv(timeout=0)
        if dt_us:
            self._ticks(dt_us * self.TICK_HZ // 1000000)
        lib.sd_node_process(node, dt_us)
        while lib.sd_node_tx_pop(node, self._tx):
            t = self._tx
            self.bus.send(can.Message(arbitration_id=t.id, is_extended_id=False,
                                      data=bytes(t.data[0:t.dlc])))


@pytest.fixture
def rig():
    channel = f"sd-co-{uuid.uuid4().hex[:8]}"
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel)
    node = canopen.BaseNode402(NODE_ID, str(EDS))
    # Generous timeouts: the machine is shared; the bridge runs in real time.
    node.sdo.RESPONSE_TIMEOUT = 1.0
    node.TIMEOUT_SWITCH_STATE_SINGLE = 1.0
    node.TIMEOUT_SWITCH_STATE_FINAL = 3.0
    node.TIMEOUT_CHECK_TPDO = 0.5
    network.add_node(node)
    bridge = Bridge(channel)
    starter = threading.Timer(0.05, bridge.start)   # boot-up only once the master listens
    starter.start()
    node.nmt.wait_for_bootup(2)
    starter.join()
    yield network, node, bridge
    network.sync.stop()
    network.disconnect()
    bridge.stop()
    assert bridge.error is None, bridge.error


def test_eds_loads_in_python_canopen_and_dbc_in_cantools():
    od = canopen.import_od(str(EDS), node_id=NODE_ID)
    assert od[0x1000].default == 0x00020192
    assert od[0x1018][4].default == 0x53440000 + NODE_ID
    assert od[0x1400][1].default == 0x200 + NODE_ID
    assert od["Target position"].index == 0x607A
    db = cantools.database.load_file(str(DBC))
    mru = db.get_message_by_frame_id(0x1B0)
    dec = mru.decode(bytes([0x10, 0x00, 0xFF, 0xFF, 0x05, 0x00, 0x07, 0x01]))
    assert dec["mru_heave"] == 160 and dec["mru_roll"] == -10 and dec["mru_status"] == 1
    assert db.get_message_by_frame_id(0x730).name == "MRU_HEARTBEAT"
    for n in range(1, 7):
        tp1 = db.get_message_by_frame_id(0x180 + n)
        assert [s.name for s in tp1.signals] == [f"statusword_{n}", f"position_actual_{n}"]
        assert db.get_message_by_frame_id(0x80 + n).length == 8
        assert db.get_message_by_frame_id(0x300 + n).length == 8


@pytest.mark.timeout(20)
def test_nmt_states_and_heartbeat(rig):
    network, node, bridge = rig
    node.sdo[0x1017].raw = 50
    node.nmt.wait_for_heartbeat(1)
    assert node.nmt.state == "PRE-OPERATIONAL"
    node.nmt.state = "OPERATIONAL"
    time.sleep(0.12)
    assert node.nmt.wait_for_heartbeat(1) == "OPERATIONAL"
    node.nmt.state = "STOPPED"
    assert node.nmt.wait_for_heartbeat(1) == "STOPPED"
    with pytest.raises(canopen.SdoCommunicationError):
        node.sdo[0x1000].raw                  # no SDO while stopped
    node.nmt.state = "PRE-OPERATIONAL"
    assert node.sdo[0x1000].raw == 0x00020192
    node.nmt.state = "RESET COMMUNICATION"
    node.nmt.wait_for_bootup(2)
    assert node.sdo[0x1017].raw == 0          # communication defaults again


@pytest.mark.timeout(30)
def test_sdo_expedited_segmented_block(rig):
    network, node, bridge = rig
    assert node.sdo[0x1008].raw == "StillDeck leg drive"           # segmented upload
    node.sdo[0x6085].raw = 1500000                                  # expedited download
    assert node.sdo[0x6085].raw == 1500000
    with pytest.raises(canopen.SdoAbortedError) as e:
        node.sdo[0x1000].raw = 1
    assert e.value.code == 0x06010002
    with pytest.raises(canopen.SdoAbortedError) as e:
        node.sdo.upload(0x1018, 9)
    assert e.value.code == 0x06090011
    with pytest.raises(canopen.SdoAbortedError) as e:
        node.sdo[0x1006].raw = 5000000
    assert e.value.code == 0x06090031
    image = bytes((i * 37 + 11) & 0xFF for i in range(1500))
    node.sdo.download(0x1F50, 1, image)                              # segmented download
    assert node.sdo[0x2F00][1].raw == len(image)
    assert node.sdo[0x2F00][2].raw == zlib.crc32(image)
    image2 = bytes((i * 13 + 5) & 0xFF for i in range(3000))
    with node.sdo.open(0x1F50, 1, "wb", size=len(image2), block_transfer=True) as f:
        f.write(image2)                                               # block download, CRC
    assert node.sdo[0x2F00][1].raw == len(image2)
    assert node.sdo[0x2F00][2].raw == zlib.crc32(image2)
    # manufacturer objects reach the drive's configuration
    node.sdo[0x2001][1].raw = 200 << 16
    cfg = bridge.ffi.new("sd_drive_config_t *")
    with bridge._lock:
        bridge.lib.sd_drive_get_config(bridge.drive, cfg)
    assert cfg.pid_kp_q16 == 200 << 16


@pytest.mark.timeout(20)
def test_pdo_remapping_and_sync_transmission(rig):
    network, node, bridge = rig
    node.tpdo.read()
    node.rpdo.read()
    assert [v.index for v in node.tpdo[1].map] == [0x6041, 0x6064]
    assert [v.index for v in node.rpdo[2].map] == [0x607A, 0x60B1]
    tp = node.tpdo[1]
    tp.clear()
    tp.add_variable(0x6041)
    tp.add_variable(0x6061)
    tp.add_variable(0x606C)
    tp.trans_type = 2
    tp.enabled = True
    tp.save()                                  # the CiA 301 procedure over SDO
    node.tpdo.read()
    assert [v.index for v in node.tpdo[1].map] == [0x6041, 0x6061, 0x606C]
    node.nmt.state = "OPERATIONAL"
    network.sync.start(0.01)
    assert tp.wait_for_reception(1) is not None
    assert tp[0x6061].raw == 8
    assert tp[0x6041].raw & 0x4F == 0x40
    assert len(tp.data) == 7
    # remapping a valid PDO is refused with the state abort
    with pytest.raises(canopen.SdoAbortedError) as e:
        node.sdo[0x1A00][1].raw = 0x60640020
    assert e.value.code == 0x08000022


def _enable(node, network):
    node.setup_402_state_machine()
    node.nmt.state = "OPERATIONAL"
    network.sync.start(0.005)
    node.state = "SWITCH ON DISABLED"
    node.state = "OPERATION ENABLED"


@pytest.mark.timeout(30)
def test_ds402_enable_and_back(rig):
    network, node, bridge = rig
    _enable(node, network)
    assert node.state == "OPERATION ENABLED"
    assert bridge.signals()["enabled"] == 1
    assert node.op_mode == "CYCLIC SYNCHRONOUS POSITION"
    node.state = "SWITCHED ON"
    assert bridge.signals()["enabled"] == 0
    node.state = "OPERATION ENABLED"
    node.state = "QUICK STOP ACTIVE"          # option 2: ramps down, then Switch On Disabled
    deadline = time.monotonic() + 2
    while node.state != "SWITCH ON DISABLED" and time.monotonic() < deadline:
        node.check_statusword(0.2)
    assert node.state == "SWITCH ON DISABLED"
    node.state = "OPERATION ENABLED"
    node.state = "SWITCH ON DISABLED"
    assert bridge.signals()["enabled"] == 0


@pytest.mark.timeout(30)
def test_csp_on_sync_moves_the_leg(rig):
    network, node, bridge = rig
    _enable(node, network)
    rp = node.rpdo[2]
    start = node.tpdo[1][0x6064].raw
    target = start
    # From here the test is the SYNC producer and the clock: one RPDO and one
    # SYNC per 5 ms of drive time, whatever the machine's load.
    network.sync.stop()
    bridge.pause()
    # 10 mm at 20 mm/s in 5 ms steps (one RPDO per SYNC period of 5 ms)
    for _ in range(100):
        target += 100
        rp[0x607A].raw = target
        rp[0x60B1].raw = 20000
        rp.transmit()
        network.sync.transmit()
        bridge.step(5000)
    rp[0x60B1].raw = 0
    rp.transmit()
    for _ in range(100):
        network.sync.transmit()
        bridge.step(5000)
    time.sleep(0.05)                           # the master's listener takes the last TPDO1
    pos = node.tpdo[1][0x6064].raw
    assert abs(pos - target) < 300, (start, target, pos, bridge.signals())
    assert abs(bridge.signals()["pos_act_um"] - target) < 300
    network.sync.start(0.005)
    bridge.resume()
    assert node.sdo[0x6062].raw == target     # position demand reached the target
    assert node.state == "OPERATION ENABLED"
    node.state = "SWITCH ON DISABLED"


@pytest.mark.timeout(30)
def test_fault_emcy_and_fault_reset(rig):
    network, node, bridge = rig
    _enable(node, network)
    bridge.vbus_adc = 4000                     # 439 V: DC bus over-voltage
    emcy = node.emcy.wait(0x3210, timeout=2)
    assert emcy is not None and emcy.register & 0x04
    deadline = time.monotonic() + 1
    while node.state != "FAULT" and time.monotonic() < deadline:
        node.check_statusword(0.2)
    assert node.state == "FAULT"
    assert bridge.signals()["enabled"] == 0
    assert node.sdo[0x603F].raw == 0x3210
    assert node.sdo[0x1003][1].raw & 0xFFFF == 0x3210
    bridge.vbus_adc = 2822
    time.sleep(0.05)
    node.state = "SWITCH ON DISABLED"          # fault reset: rising edge of bit 7
    assert node.state == "SWITCH ON DISABLED"
    assert node.sdo[0x1001].raw == 0
    node.state = "OPERATION ENABLED"
    assert bridge.signals()["enabled"] == 1
    node.state = "SWITCH ON DISABLED"


@pytest.mark.timeout(30)
def test_profile_position_reaches_target(rig):
    network, node, bridge = rig
    node.setup_402_state_machine()
    node.nmt.state = "OPERATIONAL"
    network.sync.start(0.005)
    node.op_mode = "PROFILED POSITION"
    assert node.op_mode == "PROFILED POSITION"
    node.state = "SWITCH ON DISABLED"
    node.state = "OPERATION ENABLED"
    node.sdo[0x6081].raw = 50000                 # 50 mm/s
    start = node.sdo[0x6064].raw
    node.sdo[0x607A].raw = start + 5000
    node.controlword = 0x1F                      # new set-point
    deadline = time.monotonic() + 2              # a TPDO1 already on its way predates it
    while not node.check_statusword(0.5) & 0x1000 and time.monotonic() < deadline:
        pass
    assert node.statusword & 0x1000              # acknowledged
    node.controlword = 0x0F
    deadline = time.monotonic() + 3
    while not node.check_statusword(0.5) & 0x0400 and time.monotonic() < deadline:
        pass
    assert node.statusword & 0x0400              # target reached
    # the same TPDO1 carries the position: within the window 0x6067 (100 um)
    assert abs(node.tpdo_values[0x6064] - (start + 5000)) <= 100
    assert node.sdo[0x6062].raw == start + 5000
    node.state = "SWITCH ON DISABLED"


def _emcy_after(node, start, code, timeout=2.0):
    """The first EMCY with this code logged after index start (polls the log)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for e in node.emcy.log[start:]:
            if e.code == code:
                return e
        time.sleep(0.01)
    return None


@pytest.mark.timeout(40)
def test_emcy_sequences_sync_heartbeat_and_error_reset(rig):
    """The EMCY sequences as an outside master sees them: SYNC loss 0x8100 after
    five missing SYNCs and its error reset 0x0000 when SYNC is back, a SYNC of
    the wrong length 0x8240, the master heartbeat lost 0x8130; every reset
    frame carries the error register left (0 once none)."""
    network, node, bridge = rig
    node.sdo[0x6007].raw = 0                   # codes only, no stop
    node.sdo[0x1006].raw = 10000               # SYNC every 10 ms expected
    node.nmt.state = "OPERATIONAL"
    bridge.pause()                             # drive time from here: deterministic
    for _ in range(10):
        network.sync.transmit()
        bridge.step(10000)
    start = len(node.emcy.log)
    bridge.step(40000)                         # 50 ms since the last SYNC, 4 missing: nothing yet
    time.sleep(0.1)
    assert _emcy_after(node, start, 0x8100, timeout=0.2) is None
    bridge.step(10000)                         # 60 ms > 5.5 cycles
    lost = _emcy_after(node, start, 0x8100)
    assert lost is not None and lost.register & 0x10
    network.sync.transmit()
    bridge.step(20000)
    reset = _emcy_after(node, start, 0x0000)
    assert reset is not None and reset.register == 0 and node.emcy.active == []
    # a SYNC with a counter nobody configured (0x1019 = 0): not a SYNC, EMCY 0x8240
    start = len(node.emcy.log)
    network.send_message(0x080, b"\x07")
    bridge.step(20000)
    bad = _emcy_after(node, start, 0x8240)
    assert bad is not None and bad.data[0] == 1          # the DLC it had
    network.sync.transmit()
    bridge.step(20000)
    assert _emcy_after(node, start, 0x0000) is not None
    # the master's heartbeat (node 0x7F, 100 ms) goes silent
    bridge.resume()
    node.sdo[0x1016][1].raw = (0x7F << 16) | 100
    node.sdo[0x1006].raw = 0
    bridge.pause()
    start = len(node.emcy.log)
    network.send_message(0x77F, b"\x05")
    bridge.step(50000)
    network.send_message(0x77F, b"\x05")
    bridge.step(150000)
    hb = _emcy_after(node, start, 0x8130)
    assert hb is not None and hb.data[0] == 0x7F         # which node was lost
    network.send_message(0x77F, b"\x05")
    bridge.step(20000)
    back = _emcy_after(node, start + 1, 0x0000)
    assert back is not None and back.register == 0
    bridge.resume()
    assert node.sdo[0x1001].raw == 0
    assert node.sdo[0x1003][1].raw & 0xFFFF == 0x8130    # the history keeps it


@pytest.fixture
def rig2():
    """Two drives (nodes 3 and 4) on one virtual bus with python-canopen."""
    channel = f"sd-co2-{uuid.uuid4().hex[:8]}"
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel)
    nodes, bridges = [], []
    for nid in (3, 4):
        node = canopen.BaseNode402(nid, str(EDS))
        node.sdo.RESPONSE_TIMEOUT = 1.0
        node.TIMEOUT_SWITCH_STATE_SINGLE = 1.0
        node.TIMEOUT_SWITCH_STATE_FINAL = 3.0
        network.add_node(node)
        nodes.append(node)
        bridges.append(Bridge(channel, node_id=nid))
    for b in bridges:
        b.start()
    time.sleep(0.1)
    yield network, nodes, bridges
    network.sync.stop()
    network.disconnect()
    for b in bridges:
        b.stop()
    for b in bridges:
        assert b.error is None, b.error


@pytest.mark.timeout(40)
def test_emcy_consumer_second_drive_stops_on_its_own(rig2):
    """Drive 4 faults (DC-bus over-voltage, EMCY 0x3210): drive 3 consumes that
    EMCY (0x1028) and stops the synchronised way by itself, no master command,
    ending in SWITCH ON DISABLED with the power stage off; 0x2010:4/5 say why."""
    network, (n3, n4), (b3, b4) = rig2
    assert n3.sdo[0x1028][4].raw == 0x84 and n3.sdo[0x1028][3].raw == 0x80000083
    for n in (n3, n4):
        n.setup_402_state_machine()
    network.nmt.state = "OPERATIONAL"
    network.sync.start(0.005)                  # TPDO1 (statusword) on SYNC; no SYNC supervision set
    for n in (n3, n4):
        n.state = "SWITCH ON DISABLED"
        n.state = "OPERATION ENABLED"
    assert b3.signals()["enabled"] == 1 and b4.signals()["enabled"] == 1
    b4.vbus_adc = 4000
    assert n4.emcy.wait(0x3210, timeout=2) is not None
    deadline = time.monotonic() + 2
    while n3.state != "SWITCH ON DISABLED" and time.monotonic() < deadline:
        n3.check_statusword(0.2)
    assert n3.state == "SWITCH ON DISABLED"
    assert b3.signals()["enabled"] == 0 and b3.signals()["faults"] == 0
    assert n3.sdo[0x2010][4].raw == 4 and n3.sdo[0x2010][5].raw == 0x3210
    assert n3.sdo[0x2006][4].raw == 6                    # stopped by another drive's EMCY
    b4.vbus_adc = 2822
