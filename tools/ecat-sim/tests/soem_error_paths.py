"""SOEM (pysoem) against delta-ecat-sim on the interface given: the error paths of the emulated
drives as an independent master sees them. Prints one JSON object for tests/soem.rs."""

import json
import struct
import sys

import pysoem


def abort_of(fn):
    """The SDO abort code `fn` ends with, or None."""
    try:
        fn()
    except pysoem.SdoError as e:
        return e.abort_code
    return None


m = pysoem.Master()
m.open(sys.argv[1])
out = {"found": m.config_init()}
s = m.slaves[0]
out["identity"] = [s.name, s.man, s.id, s.rev]
out["write_0x6041"] = abort_of(lambda: s.sdo_write(0x6041, 0, struct.pack("<H", 0x000F)))
out["read_0x2fff"] = abort_of(lambda: s.sdo_read(0x2FFF, 0))
out["read_0x1018_09"] = abort_of(lambda: s.sdo_read(0x1018, 9))
out["write_2_bytes_0x6060"] = abort_of(lambda: s.sdo_write(0x6060, 0, struct.pack("<h", 10)))
out["device_name"] = s.sdo_read(0x1008, 0).decode()
out["max_torque"] = struct.unpack("<H", s.sdo_read(0x6072, 0))[0]
out["supported_modes"] = struct.unpack("<I", s.sdo_read(0x6502, 0))[0]
out["statusword_pre_op"] = struct.unpack("<H", s.sdo_read(0x6041, 0))[0]
m.config_map()
out["safe_op"] = m.state_check(pysoem.SAFEOP_STATE, 500000)
out["write_0x1c12_safe_op"] = abort_of(lambda: s.sdo_write(0x1C12, 0, b"\x00"))
# The SDO information service: the object list and one description (read last: SOEM keeps the
# SDO information errors of a record's gaps in its error list).
out["objects"] = [o.index for o in s.od]
out["object_0x1c32"] = [o.name.decode() for o in s.od if o.index == 0x1C32]
m.close()
print(json.dumps(out))
