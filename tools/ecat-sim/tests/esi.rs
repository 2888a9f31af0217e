//! The shipped ESI file (config/delta-ecat-drive.xml) is what `delta-ecat-esi` writes for the
//! shipped configuration, and it agrees with what an unmodified ethercrab MainDevice finds on
//! the emulated drives: identity and name from the SII, the sync managers it configures from the
//! SII, the PDO mapping read back after a bring-up, the objects of the dictionary, and DC modes
//! whose activation the emulated ESC takes as SYNC0.

use delta_config::{EthercatSection, SyncMode};
use delta_ecat_sim::dc::Sync0;
use delta_ecat_sim::esi::{SHIPPED_PATH, esi_xml};
use delta_ecat_sim::inprocess::InProcess;
use delta_ecat_sim::od::{self, DICTIONARY, Pdo};
use delta_ethercat_io::bus::{self, MAX_PDI, MAX_SUBDEVICES, Storage};
use delta_ethercat_io::engine::Engine;
use delta_ethercat_io::pdo::{RX_PDO, TX_PDO};
use ethercrab::MainDevice;
use futures_lite::future::block_on;
use std::sync::Arc;

mod common;

/// Every `<tag ...>inner</tag>` of `xml`, as (attributes, inner text), in order.
fn elements<'a>(xml: &'a str, tag: &str) -> Vec<(&'a str, &'a str)> {
    let (open, close) = (format!("<{tag}"), format!("</{tag}>"));
    let mut out = Vec::new();
    let mut rest = xml;
    while let Some(at) = rest.find(&open) {
        let after = &rest[at + open.len()..];
        // `<Tag>` or `<Tag attr..>`, not `<TagLonger>`.
        if !after.starts_with('>') && !after.starts_with(' ') {
            rest = after;
            continue;
        }
        let head_end = after.find('>').expect("a closed start tag");
        let attrs = after[..head_end].trim();
        let body = &after[head_end + 1..];
        let end = body.find(&close).expect("an end tag");
        out.push((attrs, &body[..end]));
        rest = &body[end + close.len()..];
    }
    out
}

fn text<'a>(xml: &'a str, tag: &str) -> &'a str {
    elements(xml, tag)
        .first()
        .map(|e| e.1)
        .unwrap_or_else(|| panic!("no <{tag}>"))
}

fn attr<'a>(attrs: &'a str, name: &str) -> &'a str {
    let key = format!("{name}=\"");
    let at = attrs
        .find(&key)
        .unwrap_or_else(|| panic!("no {name} in {attrs}"))
        + key.len();
    let len = attrs[at..].find('"').unwrap();
    &attrs[at..at + len]
}

fn hex(s: &str) -> u32 {
    u32::from_str_radix(s.trim().trim_start_matches("#x"), 16).unwrap_or_else(|_| panic!("{s}"))
}

/// Start and end tags balance (comments and the declaration aside).
fn assert_well_formed(xml: &str) {
    let mut stack: Vec<&str> = Vec::new();
    let mut rest = xml;
    while let Some(at) = rest.find('<') {
        let tag_end = rest[at..].find('>').expect("a closed tag") + at;
        let tag = &rest[at + 1..tag_end];
        rest = &rest[tag_end + 1..];
        if tag.starts_with('?') || tag.starts_with("!--") || tag.ends_with('/') {
            continue;
        }
        let name = tag.split_whitespace().next().unwrap_or("");
        match name.strip_prefix('/') {
            Some(closing) => assert_eq!(stack.pop(), Some(closing), "</{closing}>"),
            None => stack.push(name),
        }
    }
    assert!(stack.is_empty(), "unclosed: {stack:?}");
}

/// (index, sub-index, bit length, data type name) of a PDO's entries.
fn pdo_entries(pdo: &str) -> Vec<(u16, u8, u8, String)> {
    elements(pdo, "Entry")
        .into_iter()
        .map(|(_, e)| {
            (
                hex(text(e, "Index")) as u16,
                text(e, "SubIndex").parse().unwrap(),
                text(e, "BitLen").parse().unwrap(),
                text(e, "DataType").to_string(),
            )
        })
        .collect()
}

#[test]
fn the_shipped_esi_is_the_generated_one() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(SHIPPED_PATH);
    let shipped = std::fs::read_to_string(&path).expect("the shipped ESI");
    let shipped_cfg = EthercatSection::shipped();
    let d = &shipped_cfg.drives[0];
    let generated = esi_xml(d, &shipped_cfg.profile(&d.profile).unwrap());
    assert!(
        shipped == generated,
        "{} is not what delta-ecat-esi writes for the shipped configuration: run \
         `delta-ecat-esi --out {SHIPPED_PATH}`",
        path.display()
    );
    assert_well_formed(&generated);
    // Every object of the dictionary, in order, and nothing else.
    let objects: Vec<u16> = elements(&generated, "Object")
        .iter()
        .map(|(_, o)| hex(text(o, "Index")) as u16)
        .collect();
    let want: Vec<u16> = DICTIONARY.iter().map(|o| o.index).collect();
    assert_eq!(objects, want);
}

#[test]
fn the_esi_agrees_with_the_sii_the_sync_managers_the_mapping_and_the_dc_modes() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = EthercatSection {
        pdu_timeout_s: 0.2,
        pdu_retries: 2,
        sm_watchdog_ms: 3000.0,
        sync: SyncMode::FreeRun,
        ..EthercatSection::shipped()
    };
    let xml = esi_xml(
        &cfg.drives[0],
        &cfg.profile(&cfg.drives[0].profile).unwrap(),
    );
    let device = text(&xml, "Device");
    let (type_attrs, type_name) = elements(device, "Type")[0];
    let sms = elements(device, "Sm");
    let seg = common::segment(&cfg);
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        // Identity and name as ethercrab reads them from the SII.
        let group = md
            .init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now)
            .await
            .expect("PRE-OP");
        for sd in group.iter(&md) {
            let id = sd.identity();
            assert_eq!(hex(text(&xml, "Id")), id.vendor_id, "vendor");
            assert_eq!(hex(attr(type_attrs, "ProductCode")), id.product_id);
            assert_eq!(hex(attr(type_attrs, "RevisionNo")), id.revision);
            assert_eq!(type_name, sd.name());
        }
        // The mailbox sync managers ethercrab configured from the SII.
        {
            let s = seg.lock().unwrap();
            let esc = s.esc(0).unwrap();
            for (n, (attrs, kind)) in sms.iter().enumerate().take(2) {
                let (start, len, control, on) = esc.sync_manager(n);
                assert!(on, "{kind} enabled");
                assert_eq!(hex(attr(attrs, "StartAddress")), u32::from(start), "{kind}");
                assert_eq!(
                    hex(attr(attrs, "ControlByte")),
                    u32::from(control),
                    "{kind}"
                );
                assert_eq!(
                    attr(attrs, "DefaultSize").parse::<u16>().unwrap(),
                    len,
                    "{kind}"
                );
            }
        }
        // delta-ethercat-io's start maps what the ESI's PDOs list.
        drop(group);
        let _engine = Engine::start(&md, &cfg, common::PERIOD_S, 0.05, 100.0, common::status())
            .await
            .expect("bring-up to OP");
        let s = seg.lock().unwrap();
        for (tag, index, direction, sm) in
            [("RxPdo", RX_PDO, Pdo::Rx, 2), ("TxPdo", TX_PDO, Pdo::Tx, 3)]
        {
            let (attrs, pdo) = elements(device, tag)[0];
            assert_eq!(attr(attrs, "Sm"), sm.to_string());
            assert_eq!(hex(text(pdo, "Index")) as u16, index);
            let esi_entries = pdo_entries(pdo);
            for i in 0..s.drives() {
                let app = &s.esc(i).unwrap().app;
                // A drive that reads a belt encoder has 0x60E4:01 mapped after the ESI's
                // entries: an object the ESI lists as TxPDO-mappable (checked below).
                let mut listed = esi_entries.clone();
                if direction == Pdo::Tx && cfg.drives[i].belt_encoder.is_some() {
                    let e = delta_config::ethercat_profile::BELT_ENCODER;
                    // The array's type carries the sub-indices' flags.
                    let array = elements(&xml, "DataType")
                        .into_iter()
                        .map(|(_, t)| t)
                        .find(|t| t.contains("<Name>DT60E4</Name>"))
                        .expect("0x60E4's type in the ESI's dictionary");
                    assert!(
                        array.contains(
                            "<SubIdx>1</SubIdx><Name>Additional position actual value 1</Name>\
                             <Type>DINT</Type>"
                        ) && array.contains("<PdoMapping>T</PdoMapping>"),
                        "{array}"
                    );
                    listed.push((e.index, e.sub, e.bits, "DINT".to_string()));
                }
                let (count, _) = app.sdo_read(index, 0).unwrap();
                assert_eq!(count as usize, listed.len(), "drive {i} {tag}");
                for (k, (obj, sub, bits, ty)) in listed.iter().enumerate() {
                    let (raw, _) = app.sdo_read(index, k as u8 + 1).unwrap();
                    assert_eq!(
                        raw,
                        u32::from(*obj) << 16 | u32::from(*sub) << 8 | u32::from(*bits),
                        "drive {i} {tag} entry {k}"
                    );
                    let e = od::entry(*obj, *sub).unwrap();
                    assert_eq!(e.pdo, direction, "{obj:#06x} mappable this way");
                    assert_eq!(e.data_type.esi_name(), *ty, "{obj:#06x}");
                    assert_eq!(e.data_type.bits(), u16::from(*bits), "{obj:#06x}");
                }
                // The process data sync manager: where the ESI puts it, as long as the PDO.
                let (attrs, _) = sms[sm];
                let (start, len, control, _) = s.esc(i).unwrap().sync_manager(sm);
                assert_eq!(hex(attr(attrs, "StartAddress")), u32::from(start));
                assert_eq!(hex(attr(attrs, "ControlByte")), u32::from(control));
                let bits: u32 = listed.iter().map(|e| u32::from(e.2)).sum();
                assert_eq!(u32::from(len), bits.div_ceil(8), "drive {i} SM{sm}");
            }
        }
    });
    // DC modes: the "DC" activation starts SYNC0 on the emulated ESC, free run does not.
    let modes = elements(device, "OpMode");
    assert_eq!(modes.len(), 2);
    for (_, m) in modes {
        let activation = (hex(text(m, "AssignActivate")) >> 8) as u8;
        let sync0 = Sync0::from_registers(activation, 1_000_000, 500_000);
        match text(m, "Name") {
            "DC" => assert!(sync0.is_some(), "DC mode runs SYNC0"),
            "FreeRun" => assert!(sync0.is_none(), "free run has no SYNC0"),
            other => panic!("unexpected DC mode {other}"),
        }
    }
}

#[test]
fn the_esi_of_a_fixed_profile_lists_the_drives_own_pdos_as_fixed_and_only_the_objects_it_has() {
    use delta_config::PdoProfile;
    use delta_config::ethercat_profile::FIXED;
    use delta_ecat_sim::drive::DriveApp;
    let cfg = EthercatSection::shipped();
    let p = PdoProfile::builtin(FIXED).unwrap();
    let xml = esi_xml(&cfg.drives[0], &p);
    assert_well_formed(&xml);
    let device = text(&xml, "Device");
    // The PDOs the emulated drive of this profile holds from power-on, marked fixed.
    let app = DriveApp::new(cfg.drives[0].clone(), p.clone(), 1, 4);
    for (tag, index, entries) in [("RxPdo", RX_PDO, &p.outputs), ("TxPdo", TX_PDO, &p.inputs)] {
        let (attrs, pdo) = elements(device, tag)[0];
        assert_eq!(attr(attrs, "Fixed"), "true", "{tag}");
        assert_eq!(hex(text(pdo, "Index")) as u16, index);
        let listed: Vec<(u16, u8, u8)> = pdo_entries(pdo).iter().map(|e| (e.0, e.1, e.2)).collect();
        let want: Vec<(u16, u8, u8)> = entries.iter().map(|e| (e.index, e.sub, e.bits)).collect();
        assert_eq!(listed, want, "{tag}");
        assert_eq!(app.sdo_read(index, 0), Ok((want.len() as u32, 1)));
        for (k, e) in entries.iter().enumerate() {
            assert_eq!(app.sdo_read(index, k as u8 + 1), Ok((e.raw(), 4)));
        }
    }
    assert!(
        xml.contains("PdoAssign=\"false\" PdoConfig=\"false\""),
        "no PDO assignment or configuration for a fixed mapping"
    );
    // The optional objects the profile lists, and not the one it does not (0x6072).
    let objects: Vec<u16> = elements(&xml, "Object")
        .iter()
        .map(|(_, o)| hex(text(o, "Index")) as u16)
        .collect();
    assert!(!objects.contains(&0x6072), "{objects:x?}");
    assert!(objects.contains(&0x10F1), "{objects:x?}");
    let want: Vec<u16> = DICTIONARY
        .iter()
        .map(|o| o.index)
        .filter(|i| *i != 0x6072)
        .collect();
    assert_eq!(objects, want);
}
