//! [`Eds::parse`]: from sections to objects, sub-objects and the device info.

use super::build::sub_def;
use super::lex::lex;
use super::values::parse_int;
use super::{
    DeviceInfo, Eds, EdsError, EdsErrorKind, EdsObject, EdsSection, EdsSubObject, ObjectList,
};
use crate::node::NodeId;
use crate::od::{AccessType, DataType, ObjectDef, ObjectKind};

enum SectionName {
    Object(u16),
    Sub(u16, u8),
    Compact,
    Other,
}

fn classify(name: &str) -> SectionName {
    let hex4 = |s: &str| {
        (s.len() == 4 && s.bytes().all(|b| b.is_ascii_hexdigit()))
            .then(|| u16::from_str_radix(s, 16).ok())
            .flatten()
    };
    if let Some(i) = hex4(name) {
        return SectionName::Object(i);
    }
    if name.len() > 4 && name.is_char_boundary(4) {
        let (head, tail) = name.split_at(4);
        if let Some(i) = hex4(head) {
            if tail.len() > 3 && tail.is_char_boundary(3) && tail[..3].eq_ignore_ascii_case("sub") {
                let n = &tail[3..];
                if (1..=2).contains(&n.len())
                    && n.bytes().all(|b| b.is_ascii_hexdigit())
                    && let Ok(s) = u8::from_str_radix(n, 16)
                {
                    return SectionName::Sub(i, s);
                }
            }
            if tail.eq_ignore_ascii_case("name") || tail.eq_ignore_ascii_case("value") {
                return SectionName::Compact;
            }
        }
    }
    SectionName::Other
}

impl Eds {
    /// Parse the text of an EDS or DCF file.
    pub fn parse(text: &str) -> Result<Eds, EdsError> {
        let sections = lex(text)?;
        let find = |name: &str| sections.iter().find(|s| s.name.eq_ignore_ascii_case(name));
        let top_err = |name: &'static str| EdsError {
            line: 1,
            section: None,
            key: None,
            kind: EdsErrorKind::MissingSection { name },
        };
        find("FileInfo").ok_or_else(|| top_err("FileInfo"))?;
        let device = find("DeviceInfo").ok_or_else(|| top_err("DeviceInfo"))?;
        let device_info = parse_device_info(device)?;
        find("MandatoryObjects").ok_or_else(|| top_err("MandatoryObjects"))?;

        let mut dummy_usage = 0u16;
        if let Some(d) = find("DummyUsage") {
            for code in 1..=7u16 {
                let key = format!("Dummy{code:04}");
                if let Some(e) = d.entry(&key) {
                    let v = parse_int(&e.value, None).map_err(|k| d.err(Some(&key), e.line, k))?;
                    if v != 0 {
                        dummy_usage |= 1 << code;
                    }
                }
            }
        }

        // Object lists.
        let mut listed: Vec<(u16, ObjectList, usize, &EdsSection)> = Vec::new();
        for (name, list) in [
            ("MandatoryObjects", ObjectList::Mandatory),
            ("OptionalObjects", ObjectList::Optional),
            ("ManufacturerObjects", ObjectList::Manufacturer),
        ] {
            let Some(s) = find(name) else { continue };
            let declared = s.int("SupportedObjects")?.unwrap_or(0).max(0) as usize;
            let found = s
                .entries
                .iter()
                .filter(|e| e.key.bytes().all(|b| b.is_ascii_digit()))
                .count();
            if declared != found {
                let line = s.entry("SupportedObjects").map_or(s.line, |e| e.line);
                return Err(s.err(
                    Some("SupportedObjects"),
                    line,
                    EdsErrorKind::SupportedObjects { declared, found },
                ));
            }
            for n in 1..=declared {
                let key = n.to_string();
                let e = s.entry(&key).ok_or_else(|| {
                    s.err(
                        None,
                        s.line,
                        EdsErrorKind::MissingListEntry { key: n, declared },
                    )
                })?;
                let v = parse_int(&e.value, None).map_err(|k| s.err(Some(&key), e.line, k))?;
                let index = u16::try_from(v).map_err(|_| {
                    s.err(
                        Some(&key),
                        e.line,
                        EdsErrorKind::InvalidNumber {
                            text: e.value.clone(),
                        },
                    )
                })?;
                if let Some(&(_, _, first, _)) = listed.iter().find(|l| l.0 == index) {
                    let _ = first;
                    return Err(s.err(Some(&key), e.line, EdsErrorKind::ListedTwice { index }));
                }
                listed.push((index, list, e.line, s));
            }
        }

        // Object and sub-index sections.
        let mut objects: Vec<EdsObject> = Vec::new();
        let mut subs: Vec<(u16, EdsSubObject)> = Vec::new();
        for s in &sections {
            match classify(&s.name) {
                SectionName::Object(index) => {
                    let list = listed
                        .iter()
                        .find(|l| l.0 == index)
                        .map(|l| l.1)
                        .ok_or_else(|| s.err(None, s.line, EdsErrorKind::NotListed { index }))?;
                    if s.entry("CompactSubObj").is_some() {
                        return Err(s.err(
                            Some("CompactSubObj"),
                            s.line,
                            EdsErrorKind::CompactUnsupported,
                        ));
                    }
                    let name = s.require("ParameterName")?.value.clone();
                    let kind = match s.entry("ObjectType") {
                        None => ObjectKind::Var,
                        Some(e) => parse_int(&e.value, None)
                            .ok()
                            .and_then(|v| u8::try_from(v).ok())
                            .and_then(ObjectKind::from_code)
                            .ok_or_else(|| {
                                s.err(
                                    Some("ObjectType"),
                                    e.line,
                                    EdsErrorKind::ObjectType {
                                        text: e.value.clone(),
                                    },
                                )
                            })?,
                    };
                    let mut obj = EdsObject {
                        index,
                        name,
                        kind,
                        list,
                        line: s.line,
                        subs: Vec::new(),
                    };
                    if kind == ObjectKind::Var {
                        obj.subs.push(parse_sub(s, 0)?);
                    }
                    objects.push(obj);
                }
                SectionName::Sub(index, sub) => subs.push((index, parse_sub(s, sub)?)),
                SectionName::Compact => {
                    return Err(s.err(None, s.line, EdsErrorKind::CompactUnsupported));
                }
                SectionName::Other => {}
            }
        }
        for &(index, _, line, s) in &listed {
            if !objects.iter().any(|o| o.index == index) {
                return Err(s.err(None, line, EdsErrorKind::ListedWithoutSection { index }));
            }
        }
        objects.sort_by_key(|o| o.index);
        for (index, sub) in subs {
            let Ok(pos) = objects.binary_search_by_key(&index, |o| o.index) else {
                return Err(EdsError {
                    line: sub.line,
                    section: Some(sub.section),
                    key: None,
                    kind: EdsErrorKind::OrphanSub { index },
                });
            };
            let obj = &mut objects[pos];
            if obj.kind == ObjectKind::Var {
                return Err(EdsError {
                    line: sub.line,
                    section: Some(sub.section),
                    key: None,
                    kind: EdsErrorKind::SubOfVar { index },
                });
            }
            obj.subs.push(sub);
        }
        for obj in &mut objects {
            obj.subs.sort_by_key(|s| s.sub);
            if obj.kind == ObjectKind::Var {
                continue;
            }
            let sec = sections
                .iter()
                .find(|s| matches!(classify(&s.name), SectionName::Object(i) if i == obj.index))
                .ok_or(EdsError {
                    line: obj.line,
                    section: None,
                    key: None,
                    kind: EdsErrorKind::OrphanSub { index: obj.index },
                })?;
            if obj.subs.first().is_none_or(|s| s.sub != 0) {
                return Err(sec.err(
                    None,
                    sec.line,
                    EdsErrorKind::MissingSub0 { index: obj.index },
                ));
            }
            let e = sec.require("SubNumber")?;
            let declared =
                parse_int(&e.value, None).map_err(|k| sec.err(Some("SubNumber"), e.line, k))?;
            if declared != obj.subs.len() as i128 {
                return Err(sec.err(
                    Some("SubNumber"),
                    e.line,
                    EdsErrorKind::SubNumber {
                        declared: declared.max(0) as usize,
                        found: obj.subs.len(),
                    },
                ));
            }
        }
        for index in [0x1000u16, 0x1001, 0x1018] {
            if objects.binary_search_by_key(&index, |o| o.index).is_err() {
                return Err(EdsError {
                    line: 1,
                    section: None,
                    key: None,
                    kind: EdsErrorKind::MandatoryObject { index },
                });
            }
        }
        let sections_owned = sections;
        Ok(Eds {
            sections: sections_owned,
            objects,
            device_info,
            dummy_usage,
        })
    }

    /// All sections, in file order.
    pub fn sections(&self) -> &[EdsSection] {
        &self.sections
    }
    /// The section named `name` (ASCII case ignored).
    pub fn section(&self, name: &str) -> Option<&EdsSection> {
        self.sections
            .iter()
            .find(|s| s.name.eq_ignore_ascii_case(name))
    }
    /// The value of `key` in section `name`.
    pub fn get(&self, section: &str, key: &str) -> Option<&str> {
        self.section(section)?.get(key)
    }
    /// `[DeviceInfo]`.
    pub fn device_info(&self) -> &DeviceInfo {
        &self.device_info
    }
    /// The objects, by increasing index.
    pub fn objects(&self) -> &[EdsObject] {
        &self.objects
    }
    /// The object at `index`.
    pub fn object(&self, index: u16) -> Option<&EdsObject> {
        let i = self
            .objects
            .binary_search_by_key(&index, |o| o.index)
            .ok()?;
        Some(&self.objects[i])
    }
    /// Whether `[DummyUsage]` enables data type `code` as a dummy mapping entry.
    pub fn dummy_usage(&self, code: u16) -> bool {
        (1..=7).contains(&code) && self.dummy_usage & (1 << code) != 0
    }

    /// The object definitions for `node` (resolving `$NODEID`), values checked against
    /// their data types.
    pub fn object_defs(&self, node: NodeId) -> Result<Vec<ObjectDef>, EdsError> {
        self.objects
            .iter()
            .map(|o| {
                let subs = o
                    .subs
                    .iter()
                    .map(|s| sub_def(s, node))
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(ObjectDef {
                    index: o.index,
                    name: o.name.clone(),
                    kind: o.kind,
                    subs,
                })
            })
            .collect()
    }

    pub(super) fn sub_location(&self, index: u16, sub: u8) -> (usize, Option<String>) {
        match self.object(index) {
            Some(o) => match o.subs.iter().find(|s| s.sub == sub) {
                Some(s) => (s.line, Some(s.section.clone())),
                None => (o.line, Some(format!("{index:04X}"))),
            },
            None => (1, None),
        }
    }
}

fn parse_sub(s: &EdsSection, sub: u8) -> Result<EdsSubObject, EdsError> {
    if s.entry("CompactSubObj").is_some() {
        return Err(s.err(
            Some("CompactSubObj"),
            s.line,
            EdsErrorKind::CompactUnsupported,
        ));
    }
    if (sub != 0 || matches!(classify(&s.name), SectionName::Sub(..)))
        && let Some(e) = s.entry("ObjectType")
        && parse_int(&e.value, None).ok() != Some(7)
    {
        return Err(s.err(Some("ObjectType"), e.line, EdsErrorKind::SubObjectType));
    }
    let name = s.require("ParameterName")?.value.clone();
    let dt = s.require("DataType")?;
    let code = parse_int(&dt.value, None).map_err(|k| s.err(Some("DataType"), dt.line, k))?;
    let data_type = DataType::from_code(u16::try_from(code).unwrap_or(0xFFFF));
    if !data_type.is_numeric() && !data_type.is_bytes() {
        return Err(s.err(
            Some("DataType"),
            dt.line,
            EdsErrorKind::UnsupportedDataType { data_type },
        ));
    }
    let at = s.require("AccessType")?;
    let access = AccessType::parse(&at.value).ok_or_else(|| {
        s.err(
            Some("AccessType"),
            at.line,
            EdsErrorKind::AccessType {
                text: at.value.clone(),
            },
        )
    })?;
    let pdo_mapping = match s.int("PDOMapping")? {
        None | Some(0) => false,
        Some(1) => true,
        Some(_) => {
            let e = s.entry("PDOMapping").map_or(s.line, |e| e.line);
            return Err(s.err(
                Some("PDOMapping"),
                e,
                EdsErrorKind::InvalidValue {
                    text: s.get("PDOMapping").unwrap_or("").to_owned(),
                    data_type: DataType::Boolean,
                    reason: "use 0 or 1",
                },
            ));
        }
    };
    Ok(EdsSubObject {
        sub,
        name,
        data_type,
        access,
        pdo_mapping,
        default_value: s.entry("DefaultValue").cloned(),
        low_limit: s.entry("LowLimit").cloned(),
        high_limit: s.entry("HighLimit").cloned(),
        parameter_value: s.entry("ParameterValue").cloned(),
        section: s.name.clone(),
        line: s.line,
    })
}

fn parse_device_info(s: &EdsSection) -> Result<DeviceInfo, EdsError> {
    let u32_of = |key: &'static str| -> Result<Option<u32>, EdsError> {
        match s.int(key)? {
            None => Ok(None),
            Some(v) => u32::try_from(v).map(Some).map_err(|_| {
                let e = s.entry(key).map_or(s.line, |e| e.line);
                s.err(
                    Some(key),
                    e,
                    EdsErrorKind::InvalidValue {
                        text: s.get(key).unwrap_or("").to_owned(),
                        data_type: DataType::Unsigned32,
                        reason: "out of the type's range",
                    },
                )
            }),
        }
    };
    let flag =
        |key: &'static str| -> Result<bool, EdsError> { Ok(s.int(key)?.is_some_and(|v| v != 0)) };
    let text = |key: &str| s.get(key).map(str::to_owned);
    let mut baud_rates_kbit = Vec::new();
    for rate in [10u16, 20, 50, 125, 250, 500, 800, 1000] {
        let key = format!("BaudRate_{rate}");
        if let Some(e) = s.entry(&key)
            && parse_int(&e.value, None).map_err(|k| s.err(Some(&key), e.line, k))? != 0
        {
            baud_rates_kbit.push(rate);
        }
    }
    Ok(DeviceInfo {
        vendor_name: text("VendorName"),
        vendor_number: u32_of("VendorNumber")?,
        product_name: text("ProductName"),
        product_number: u32_of("ProductNumber")?,
        revision_number: u32_of("RevisionNumber")?,
        order_code: text("OrderCode"),
        baud_rates_kbit,
        simple_boot_up_master: flag("SimpleBootUpMaster")?,
        simple_boot_up_slave: flag("SimpleBootUpSlave")?,
        granularity: u32_of("Granularity")?.unwrap_or(8).min(64) as u8,
        dynamic_channels_supported: flag("DynamicChannelsSupported")?,
        group_messaging: flag("GroupMessaging")?,
        nr_of_rx_pdo: u32_of("NrOfRXPDO")?.unwrap_or(0).min(512) as u16,
        nr_of_tx_pdo: u32_of("NrOfTXPDO")?.unwrap_or(0).min(512) as u16,
        lss_supported: flag("LSS_Supported")?,
    })
}
