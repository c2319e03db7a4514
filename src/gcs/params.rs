//! The MAVLink parameter protocol against the vehicle's parameter store:
//! PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET. It keeps no state
//! and answers with messages and where they go; the server sends them.

use super::link::{Dest, Reply};
use super::mav::*;
use super::texts::EdgeTexts;
use crate::params::file::ValueError;
use crate::params::{table, ParamKind, TABLE};
use crate::vehicle::{Applied, Autopilot, RefusalReason, Severity, VehicleCommand};
use mavlink::MavHeader;

/// A PARAM_SET for a name the vehicle does not have; its `Display` is
/// what the operator reads. (A value the vehicle refuses is its own
/// refusal, [`crate::vehicle::ParamValueRefused`].)
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("Param {name} does not exist")]
pub struct UnknownParam {
    pub name: String,
}

/// A parameter name as sent (NUL-padded, at most 16 characters).
pub fn name_of(id: &mavlink::types::CharArray<16>) -> String {
    id.to_str().unwrap_or("").trim_end_matches('\0').to_string()
}

/// Parameter value as it goes on the wire (ArduPilot's C-cast encoding for integers).
pub fn value_msg(index: usize, value: f64) -> MavMessage {
    let def = &TABLE[index];
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: value as f32,
        param_count: TABLE.len() as u16,
        param_index: index as u16,
        param_id: def.name.into(),
        param_type: match def.kind {
            ParamKind::Float => MavParamType::MAV_PARAM_TYPE_REAL32,
            ParamKind::Int => MavParamType::MAV_PARAM_TYPE_INT32,
        },
    })
}

fn error_msg(header: MavHeader, name: &str, index: i16, error: MavParamError) -> MavMessage {
    MavMessage::PARAM_ERROR(PARAM_ERROR_DATA {
        param_index: index,
        target_system: header.system_id as u8,
        target_component: header.component_id,
        param_id: name.into(),
        error,
    })
}

/// PARAM_REQUEST_LIST: every parameter, to the link that asked.
pub fn request_list(ap: &Autopilot, reply: Dest, out: &mut Vec<Reply>) {
    for (i, v) in ap.params().values().iter().enumerate().take(TABLE.len()) {
        out.push((reply, value_msg(i, *v)));
    }
}

/// PARAM_REQUEST_READ: by index, or by name when the index is negative.
pub fn request_read(
    ap: &Autopilot,
    reply: Dest,
    header: MavHeader,
    r: &PARAM_REQUEST_READ_DATA,
    out: &mut Vec<Reply>,
) {
    let index = if r.param_index >= 0 {
        Some(r.param_index as usize).filter(|i| *i < TABLE.len())
    } else {
        table::find(&name_of(&r.param_id))
    };
    let msg = match index {
        Some(i) => value_msg(i, ap.params().values()[i]),
        None => error_msg(
            header,
            &name_of(&r.param_id),
            r.param_index,
            MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST,
        ),
    };
    out.push((reply, msg));
}

/// PARAM_SET: the new value to every link; a refusal to the sender as
/// PARAM_ERROR and the value kept, with the reason as STATUSTEXT (the
/// vehicle's, for a value it refuses).
pub fn set(
    ap: &mut Autopilot,
    texts: &mut EdgeTexts,
    reply: Dest,
    header: MavHeader,
    s: &PARAM_SET_DATA,
    out: &mut Vec<Reply>,
) {
    let name = name_of(&s.param_id);
    let Some(index) = table::find(&name) else {
        let msg = error_msg(
            header,
            &name,
            -1,
            MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST,
        );
        texts.say(ap, Severity::Warning, UnknownParam { name }.to_string());
        out.push((reply, msg));
        return;
    };
    let cmd = VehicleCommand::SetParam {
        index,
        value: f64::from(s.param_value),
    };
    match ap.apply(cmd) {
        Ok(Applied::ParamChanged { value, .. }) => out.push((Dest::All, value_msg(index, value))),
        Ok(_) => out.push((Dest::All, value_msg(index, ap.params().values()[index]))),
        Err(refusal) => {
            let why = match refusal.reason() {
                RefusalReason::ParamValue(r) => Some(r.why),
                _ => None,
            };
            let error = match why {
                Some(ValueError::ReadOnly) => MavParamError::MAV_PARAM_ERROR_READ_ONLY,
                Some(ValueError::NotInteger) => MavParamError::MAV_PARAM_ERROR_TYPE_MISMATCH,
                _ => MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE,
            };
            let current = ap.params().values()[index];
            out.push((
                reply,
                error_msg(header, TABLE[index].name, index as i16, error),
            ));
            out.push((reply, value_msg(index, current)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::navigation::geo::GeoPoint;
    use crate::params::{ParamStore, P};

    const GCS: MavHeader = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };

    fn ap() -> Autopilot {
        Autopilot::new(ParamStore::new(), GeoPoint::new(22.319, 87.3091, 40.0), 0.0)
    }

    fn set_msg(name: &str, value: f32) -> PARAM_SET_DATA {
        PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }
    }

    fn said(tx: &mut EdgeTexts, ap: &mut Autopilot) -> Vec<String> {
        tx.drain(ap).into_iter().map(|(_, t)| t).collect()
    }

    #[test]
    fn a_new_value_goes_to_every_link() {
        let mut ap = ap();
        let mut tx = EdgeTexts::default();
        let mut out = Vec::new();
        set(
            &mut ap,
            &mut tx,
            Dest::Link(2),
            GCS,
            &set_msg("CRUISE_SPEED", 1.25),
            &mut out,
        );
        assert_eq!(out.len(), 1);
        let (dest, MavMessage::PARAM_VALUE(v)) = &out[0] else {
            panic!("{out:?}");
        };
        assert_eq!((*dest, v.param_value), (Dest::All, 1.25));
        assert_eq!(ap.params().get(P::CRUISE_SPEED), 1.25);
        assert!(said(&mut tx, &mut ap).is_empty());
    }

    #[test]
    fn a_refused_value_is_answered_to_the_sender_with_the_old_one() {
        let mut ap = ap();
        let mut tx = EdgeTexts::default();
        let before = ap.params().get(P::CRUISE_SPEED);
        for (value, error, text) in [
            (
                f32::NAN,
                MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE,
                "Param CRUISE_SPEED = NaN refused: value is not a finite number".to_string(),
            ),
            (
                1000.0,
                MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE,
                format!(
                    "Param CRUISE_SPEED = 1000 refused: outside [{}, {}]",
                    TABLE[P::CRUISE_SPEED as usize].min,
                    TABLE[P::CRUISE_SPEED as usize].max
                ),
            ),
        ] {
            let mut out = Vec::new();
            set(
                &mut ap,
                &mut tx,
                Dest::Link(2),
                GCS,
                &set_msg("CRUISE_SPEED", value),
                &mut out,
            );
            let [(d1, MavMessage::PARAM_ERROR(e)), (d2, MavMessage::PARAM_VALUE(v))] = &out[..]
            else {
                panic!("{out:?}");
            };
            assert_eq!((*d1, *d2), (Dest::Link(2), Dest::Link(2)));
            assert_eq!(e.error, error);
            assert_eq!(f64::from(v.param_value), before);
            assert_eq!(said(&mut tx, &mut ap), vec![text]);
        }
        assert_eq!(ap.params().get(P::CRUISE_SPEED), before);
        let mut out = Vec::new();
        set(
            &mut ap,
            &mut tx,
            Dest::Link(2),
            GCS,
            &set_msg("FORMAT_VERSION", 3.0),
            &mut out,
        );
        assert!(matches!(
            &out[0].1,
            MavMessage::PARAM_ERROR(e) if e.error == MavParamError::MAV_PARAM_ERROR_READ_ONLY
        ));
    }

    #[test]
    fn unknown_names_and_indices() {
        let mut ap = ap();
        let mut tx = EdgeTexts::default();
        let mut out = Vec::new();
        set(
            &mut ap,
            &mut tx,
            Dest::Link(0),
            GCS,
            &set_msg("NO_SUCH_PARAM", 1.0),
            &mut out,
        );
        assert!(matches!(
            &out[..],
            [(Dest::Link(0), MavMessage::PARAM_ERROR(e))]
                if e.error == MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST && e.param_index == -1
        ));
        assert_eq!(
            said(&mut tx, &mut ap),
            vec!["Param NO_SUCH_PARAM does not exist"]
        );
        let read = |index: i16, name: &str| PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
        };
        let mut out = Vec::new();
        request_read(&ap, Dest::Link(0), GCS, &read(-1, "CRUISE_SPEED"), &mut out);
        request_read(
            &ap,
            Dest::Link(0),
            GCS,
            &read(P::CRUISE_SPEED as i16, ""),
            &mut out,
        );
        request_read(
            &ap,
            Dest::Link(0),
            GCS,
            &read(TABLE.len() as i16, ""),
            &mut out,
        );
        let want = P::CRUISE_SPEED as u16;
        assert!(matches!(&out[0].1, MavMessage::PARAM_VALUE(v) if v.param_index == want));
        assert!(matches!(&out[1].1, MavMessage::PARAM_VALUE(v) if v.param_index == want));
        assert!(matches!(&out[2].1, MavMessage::PARAM_ERROR(_)));
        let mut out = Vec::new();
        request_list(&ap, Dest::Link(1), &mut out);
        assert_eq!(out.len(), TABLE.len());
    }
}
