//! [`ObjectDictionary::from_eds`]: the definitions of a node, the dictionary, the default
//! PDO parameters checked as the write path would check them.

use super::values::{parse_bytes, parse_value};
use super::{Eds, EdsEntry, EdsError, EdsErrorKind, EdsSubObject};
use crate::node::NodeId;
use crate::od::{DefaultValue, ObjectDictionary, OdBuildError, SubObjectDef};
use crate::pdo::mapping::{MAX_PDO_BITS, MappingEntry, MappingError, validate_entry};
use crate::pdo::{CommParams, PdoId, PdoParam, TransmissionType};

pub(super) fn sub_def(s: &EdsSubObject, node: NodeId) -> Result<SubObjectDef, EdsError> {
    let err = |e: &EdsEntry, kind| EdsError {
        line: e.line,
        section: Some(s.section.clone()),
        key: Some(e.key.clone()),
        kind,
    };
    let ty = s.data_type;
    let mut def = SubObjectDef::new(s.sub, s.name.clone(), ty, s.access);
    def.pdo_mappable = s.pdo_mapping;
    if let Some(e) = &s.default_value {
        def.default = if ty.is_numeric() {
            DefaultValue::Value(parse_value(&e.value, ty, Some(node)).map_err(|k| err(e, k))?)
        } else {
            DefaultValue::Bytes(parse_bytes(&e.value, ty).map_err(|k| err(e, k))?)
        };
    }
    for (slot, entry) in [
        (&mut def.low_limit, &s.low_limit),
        (&mut def.high_limit, &s.high_limit),
    ] {
        if let Some(e) = entry {
            if !ty.is_numeric() {
                return Err(err(
                    e,
                    EdsErrorKind::InvalidValue {
                        text: e.value.clone(),
                        data_type: ty,
                        reason: "limits apply to numeric types only; remove the key",
                    },
                ));
            }
            if !e.value.trim().is_empty() {
                *slot = Some(parse_value(&e.value, ty, Some(node)).map_err(|k| err(e, k))?);
            }
        }
    }
    Ok(def)
}

impl ObjectDictionary {
    /// Build the dictionary of node `node` from an EDS: defaults resolved (`$NODEID`),
    /// checked against types and limits; default PDO parameters checked as the write path
    /// would (transmission types; each mapped entry exists, is mappable, has its type's
    /// length; at most 64 bits). A valid PDO with an empty default mapping is accepted (and
    /// stays inactive). The dictionary enforces the PDO parameter rules on network writes
    /// ([`crate::pdo::rules::VALIDATOR`] is registered).
    pub fn from_eds(eds: &Eds, node: NodeId) -> Result<ObjectDictionary, EdsError> {
        let defs = eds.object_defs(node)?;
        let mut od = ObjectDictionary::new(defs).map_err(|e| {
            let (index, sub) = build_error_location(&e);
            let (line, section) = eds.sub_location(index, sub);
            EdsError {
                line,
                section,
                key: None,
                kind: EdsErrorKind::Build { what: e },
            }
        })?;
        for code in 1..=7 {
            od.set_dummy_usage(code, eds.dummy_usage(code));
        }
        od.add_validator(crate::pdo::rules::VALIDATOR);
        check_default_pdos(eds, &od)?;
        Ok(od)
    }

    /// Parse EDS text and build the dictionary of node `node`.
    pub fn from_eds_str(text: &str, node: NodeId) -> Result<ObjectDictionary, EdsError> {
        ObjectDictionary::from_eds(&Eds::parse(text)?, node)
    }
}

fn build_error_location(e: &OdBuildError) -> (u16, u8) {
    match *e {
        OdBuildError::DuplicateObject { index } | OdBuildError::VarShape { index } => (index, 0),
        OdBuildError::DuplicateSubIndex { index, sub }
        | OdBuildError::UnsupportedDataType { index, sub, .. }
        | OdBuildError::DefaultType { index, sub, .. }
        | OdBuildError::LimitType { index, sub, .. }
        | OdBuildError::LimitsInverted { index, sub }
        | OdBuildError::DefaultOutOfRange { index, sub }
        | OdBuildError::DefaultTooLong { index, sub, .. } => (index, sub),
    }
}

fn check_default_pdos(eds: &Eds, od: &ObjectDictionary) -> Result<(), EdsError> {
    let at = |index: u16, sub: u8, kind: EdsErrorKind| {
        let (line, section) = eds.sub_location(index, sub);
        EdsError {
            line,
            section,
            key: Some("DefaultValue".to_owned()),
            kind,
        }
    };
    for obj in od.objects() {
        let index = obj.index();
        let Some((pdo, param)) = PdoId::from_index(index) else {
            continue;
        };
        match param {
            PdoParam::Communication => {
                if CommParams::read(od, pdo).is_err() {
                    return Err(at(
                        index,
                        0,
                        EdsErrorKind::Mapping {
                            error: MappingError::CommRecord { index },
                        },
                    ));
                }
                if let Ok(tt) = od.get_u8(index, 2)
                    && !TransmissionType::from_u8(tt).allowed_for(pdo.kind)
                {
                    return Err(at(index, 2, EdsErrorKind::TransmissionType { tt }));
                }
            }
            PdoParam::Mapping => {
                let Ok(count) = od.get_u8(index, 0) else {
                    continue;
                };
                let mut bits = 0u32;
                for sub in 1..=count {
                    let Ok(raw) = od.get_u32(index, sub) else {
                        return Err(at(
                            index,
                            0,
                            EdsErrorKind::Mapping {
                                error: MappingError::TooManyEntries {
                                    count: count as usize,
                                },
                            },
                        ));
                    };
                    let entry = MappingEntry::from_raw(raw);
                    validate_entry(od, pdo.kind, entry)
                        .map_err(|error| at(index, sub, EdsErrorKind::Mapping { error }))?;
                    bits += entry.bits as u32;
                }
                if bits > MAX_PDO_BITS {
                    return Err(at(
                        index,
                        0,
                        EdsErrorKind::Mapping {
                            error: MappingError::TooLong { bits },
                        },
                    ));
                }
            }
        }
    }
    Ok(())
}
