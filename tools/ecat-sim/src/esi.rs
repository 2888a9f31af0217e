//! The ESI file (ETG.2000 EtherCAT Slave Information) of the emulated drive, written from what
//! the emulator serves: the identity and the sync managers of its SII ([`crate::esc`]), the
//! object dictionary ([`crate::od`]) with the values of a drive at power-on, the PDOs
//! `delta-ethercat-io` maps ([`delta_ethercat_io::pdo`]) and the DC modes its ESC runs
//! ([`crate::dc`]). `config/delta-ecat-drive.xml` is this output for the shipped `[ethercat]`;
//! a test holds the two equal.

use crate::dc;
use crate::drive::{DEVICE_TYPE, DriveApp, REVISION};
use crate::esc::{self, MBX_IN_ADDR, MBX_LEN, MBX_OUT_ADDR, PD_IN_ADDR, PD_OUT_ADDR};
use crate::od::{self, Access, DICTIONARY, DataType, ObjectCode, Pdo};
use delta_config::DriveEntry;
use delta_config::{MappingKind, PdoProfile};
use delta_ethercat_io::pdo::Entry;
use std::fmt::Write;

/// The ESI of the shipped configuration, relative to the checkout.
pub const SHIPPED_PATH: &str = "config/delta-ecat-drive.xml";
/// The vendor's name in the ESI.
pub const VENDOR_NAME: &str = "delta-rt";

/// The sync managers as the SII describes them: (ESI type, start, default size, control byte).
pub const SYNC_MANAGERS: [(&str, u16, u16, u8); 4] = [
    ("MBoxOut", MBX_OUT_ADDR, MBX_LEN, esc::SM_CONTROL_MBX_OUT),
    ("MBoxIn", MBX_IN_ADDR, MBX_LEN, esc::SM_CONTROL_MBX_IN),
    ("Outputs", PD_OUT_ADDR, 0, esc::SM_CONTROL_OUTPUTS),
    ("Inputs", PD_IN_ADDR, 0, esc::SM_CONTROL_INPUTS),
];

/// The DC modes: (name, description, 0x0980/0x0981 as the ESI's `AssignActivate` word).
pub const DC_MODES: [(&str, &str, u16); 2] = [
    (
        "DC",
        "DC SYNC0: outputs act and inputs latch on SYNC0",
        (dc::ACTIVATE_CYCLIC as u16 | dc::ACTIVATE_SYNC0 as u16) << 8,
    ),
    ("FreeRun", "Free run: on the frame's arrival", 0),
];

fn hex_bytes(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02X}")).collect()
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The ESI name of the data type of a record or array object.
fn record_type(index: u16) -> String {
    format!("DT{index:04X}")
}

/// Bit offsets of a record's sub-indices in ETG.2000's layout: sub-index 0 takes 16 bits.
fn bit_offsets(subs: &[od::Sub]) -> Vec<u16> {
    let mut at = 0u16;
    subs.iter()
        .map(|s| {
            let here = at;
            at += if s.sub == 0 { 16 } else { s.data_type.bits() };
            here
        })
        .collect()
}

fn flags(s: &od::Sub) -> String {
    let access = match s.access {
        Access::ReadOnly => "<Access>ro</Access>".to_string(),
        Access::ReadWrite => "<Access>rw</Access>".to_string(),
        Access::ReadWritePreOp => "<Access WriteRestrictions=\"PreOp\">rw</Access>".to_string(),
    };
    let mapping = match s.pdo {
        Pdo::No => "",
        Pdo::Rx => "<PdoMapping>R</PdoMapping>",
        Pdo::Tx => "<PdoMapping>T</PdoMapping>",
    };
    format!("<Flags>{access}{mapping}</Flags>")
}

/// The power-on value of a sub-index as ETG.2000 `DefaultData` (little-endian hex), for what
/// is no process data.
fn default_data(app: &DriveApp, index: u16, s: &od::Sub) -> String {
    if s.pdo != Pdo::No {
        return String::new();
    }
    match app.sdo_read_bytes(index, s.sub) {
        Ok(bytes) => format!(
            "<Info><DefaultData>{}</DefaultData></Info>",
            hex_bytes(&bytes)
        ),
        Err(_) => String::new(),
    }
}

fn pdo_xml(
    out: &mut String,
    (tag, sm, index, name): (&str, u8, u16, &str),
    fixed: bool,
    entries: &[Entry],
) {
    let _ = writeln!(
        out,
        "        <{tag} Fixed=\"{fixed}\" Mandatory=\"true\" Sm=\"{sm}\">\n          \
         <Index>#x{index:04X}</Index>\n          <Name>{name}</Name>"
    );
    for e in entries {
        let (obj_name, ty) = od::object(e.index)
            .and_then(|o| o.sub(e.sub).map(|s| (o.name, s.data_type)))
            .expect("the emulator serves profiles of objects of the dictionary");
        let _ = writeln!(
            out,
            "          <Entry><Index>#x{:04X}</Index><SubIndex>{}</SubIndex><BitLen>{}</BitLen>\
             <Name>{}</Name><DataType>{}</DataType></Entry>",
            e.index,
            e.sub,
            e.bits,
            escape(obj_name),
            ty.esi_name()
        );
    }
    let _ = writeln!(out, "        </{tag}>");
}

/// The ESI file of drives with identity `entry` (vendor and product id of `[ethercat]`) as the
/// emulator serves them with PDO `profile` (its PDOs, fixed or not, and its optional objects).
/// `profile` must be one the emulator serves ([`crate::Segment`] checks it).
pub fn esi_xml(entry: &DriveEntry, profile: &PdoProfile) -> String {
    let app = DriveApp::new(entry.clone(), profile.clone(), 0, dc::SYNC_ERROR_LIMIT);
    let missing = app.missing_objects().to_vec();
    let has = |o: &&od::Object| !missing.contains(&o.index);
    let sii = esc::sii_image(entry.vendor_id, entry.product_id, 0, od::DEVICE_NAME);
    let mut o = String::new();
    let _ = writeln!(o, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        o,
        "<!-- Written by delta-ecat-esi from the emulator's object dictionary: do not edit. -->"
    );
    let _ = writeln!(
        o,
        "<EtherCATInfo xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" \
         xsi:noNamespaceSchemaLocation=\"EtherCATInfo.xsd\" Version=\"1.6\">"
    );
    let _ = writeln!(
        o,
        "  <Vendor>\n    <Id>#x{:08X}</Id>\n    <Name>{VENDOR_NAME}</Name>\n  </Vendor>",
        entry.vendor_id
    );
    let _ = writeln!(o, "  <Descriptions>\n    <Groups>\n      <Group>");
    let _ = writeln!(
        o,
        "        <Type>DeltaRtDrives</Type>\n        <Name LcId=\"1033\">delta-rt CiA 402 \
         drives</Name>\n      </Group>\n    </Groups>\n    <Devices>"
    );
    let _ = writeln!(o, "      <Device Physics=\"YY\">");
    let _ = writeln!(
        o,
        "        <Type ProductCode=\"#x{:08X}\" RevisionNo=\"#x{REVISION:08X}\">{}</Type>",
        entry.product_id,
        od::DEVICE_NAME
    );
    let _ = writeln!(
        o,
        "        <Name LcId=\"1033\">{} (CiA 402 servo drive, cyclic synchronous torque)</Name>",
        od::DEVICE_NAME
    );
    let _ = writeln!(o, "        <GroupType>DeltaRtDrives</GroupType>");
    // Profile 402, device type's additional information (servo drive) in the high word.
    let _ = writeln!(
        o,
        "        <Profile>\n          <ProfileNo>{}</ProfileNo>\n          \
         <AddInfo>{}</AddInfo>\n          <Dictionary>\n            <DataTypes>",
        DEVICE_TYPE & 0xFFFF,
        DEVICE_TYPE >> 16
    );
    let mut base: Vec<DataType> = Vec::new();
    for s in DICTIONARY.iter().flat_map(|o| o.subs) {
        if !base.contains(&s.data_type) {
            base.push(s.data_type);
        }
    }
    for t in &base {
        let _ = writeln!(
            o,
            "              <DataType><Name>{}</Name><BitSize>{}</BitSize></DataType>",
            t.esi_name(),
            t.bits()
        );
    }
    for obj in DICTIONARY
        .iter()
        .filter(has)
        .filter(|o| o.code != ObjectCode::Var)
    {
        let offsets = bit_offsets(obj.subs);
        let size = offsets.last().copied().unwrap_or(0)
            + obj.subs.last().map_or(0, |s| s.data_type.bits());
        let _ = writeln!(
            o,
            "              <DataType><Name>{}</Name><BitSize>{size}</BitSize>",
            record_type(obj.index)
        );
        for (s, at) in obj.subs.iter().zip(offsets) {
            let _ = writeln!(
                o,
                "                <SubItem><SubIdx>{}</SubIdx><Name>{}</Name><Type>{}</Type>\
                 <BitSize>{}</BitSize><BitOffs>{at}</BitOffs>{}</SubItem>",
                s.sub,
                escape(s.name),
                s.data_type.esi_name(),
                s.data_type.bits(),
                flags(s)
            );
        }
        let _ = writeln!(o, "              </DataType>");
    }
    let _ = writeln!(o, "            </DataTypes>\n            <Objects>");
    for obj in DICTIONARY.iter().filter(has) {
        let _ = write!(
            o,
            "              <Object><Index>#x{:04X}</Index><Name>{}</Name>",
            obj.index,
            escape(obj.name)
        );
        if obj.code == ObjectCode::Var {
            let s = &obj.subs[0];
            let _ = writeln!(
                o,
                "<Type>{}</Type><BitSize>{}</BitSize>{}{}</Object>",
                s.data_type.esi_name(),
                s.data_type.bits(),
                default_data(&app, obj.index, s),
                flags(s)
            );
        } else {
            let offsets = bit_offsets(obj.subs);
            let size = offsets.last().copied().unwrap_or(0)
                + obj.subs.last().map_or(0, |s| s.data_type.bits());
            let _ = writeln!(
                o,
                "<Type>{}</Type><BitSize>{size}</BitSize><Info>",
                record_type(obj.index)
            );
            for s in obj.subs {
                let _ = writeln!(
                    o,
                    "                <SubItem><Name>{}</Name>{}</SubItem>",
                    escape(s.name),
                    default_data(&app, obj.index, s)
                );
            }
            let _ = writeln!(o, "              </Info></Object>");
        }
    }
    let _ = writeln!(
        o,
        "            </Objects>\n          </Dictionary>\n        </Profile>"
    );
    let _ = writeln!(
        o,
        "        <Fmmu>Outputs</Fmmu>\n        <Fmmu>Inputs</Fmmu>"
    );
    for (kind, start, size, control) in SYNC_MANAGERS {
        let size = if size > 0 {
            format!(" DefaultSize=\"{size}\"")
        } else {
            String::new()
        };
        let _ = writeln!(
            o,
            "        <Sm{size} StartAddress=\"#x{start:04X}\" ControlByte=\"#x{control:02X}\" \
             Enable=\"1\">{kind}</Sm>"
        );
    }
    let fixed = profile.mapping == MappingKind::Fixed;
    let rx = ("RxPdo", 2, profile.rx_pdo, "RxPDO");
    pdo_xml(&mut o, rx, fixed, &profile.outputs);
    let tx = ("TxPdo", 3, profile.tx_pdo, "TxPDO");
    pdo_xml(&mut o, tx, fixed, &profile.inputs);
    let _ = writeln!(
        o,
        "        <Mailbox DataLinkLayer=\"true\">\n          <CoE SdoInfo=\"true\" \
         PdoAssign=\"{flexible}\" PdoConfig=\"{flexible}\" CompleteAccess=\"false\" \
         SegmentedSdo=\"false\"/>\n        </Mailbox>",
        flexible = !fixed
    );
    let _ = writeln!(o, "        <Dc>");
    for (name, desc, assign) in DC_MODES {
        let sync0 = if assign != 0 {
            "<CycleTimeSync0 Factor=\"1\">0</CycleTimeSync0><ShiftTimeSync0>0</ShiftTimeSync0>"
        } else {
            ""
        };
        let _ = writeln!(
            o,
            "          <OpMode><Name>{name}</Name><Desc>{desc}</Desc>\
             <AssignActivate>#x{assign:04X}</AssignActivate>{sync0}</OpMode>"
        );
    }
    let _ = writeln!(o, "        </Dc>");
    // The ESC configuration area, words 0..7 less the checksum (tools compute it).
    let _ = writeln!(
        o,
        "        <Eeprom>\n          <ByteSize>{}</ByteSize>\n          \
         <ConfigData>{}</ConfigData>\n        </Eeprom>",
        sii.len(),
        hex_bytes(&sii[..14])
    );
    let _ = writeln!(
        o,
        "      </Device>\n    </Devices>\n  </Descriptions>\n</EtherCATInfo>"
    );
    o
}
