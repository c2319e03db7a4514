//! MAVLink 2 message signing and SYSID_ENFORCE as ground stations see them,
//! on virtual time: SETUP_SIGNING installs the key, unsigned / wrongly
//! signed / replayed messages are dropped, the vehicle's messages are
//! signed, a trusted link is exempt, the key survives a restart, an
//! all-zero key disables signing; setup is refused while armed; with
//! SYSID_ENFORCE only the configured ground station is obeyed.
//!
//! Each ground station of the end-to-end test (a TCP connection of its own)
//! is a link of its own here, and a ground station sees what goes to its
//! link. The restart is a new vehicle booted later (the Unix clock runs
//! on) with the signing key the first one wrote to its disk, as a restarted
//! process loads it. The end-to-end suite keeps the `signing` subcommand
//! installing a key offline (a real process and a real file).
//!
//! Each test and the end-to-end test it replaces (every assertion kept),
//! from `tests/e2e/test_signing.py`:
//! - `signing_end_to_end` ← `test_signing_end_to_end`
//! - `setup_signing_is_refused_while_armed` ← `test_setup_signing_refused_while_armed`
//! - `sysid_enforce_only_obeys_the_configured_gcs` ← `test_sysid_enforce_only_obeys_the_configured_gcs`

mod common;

use common::{param_name, text_of, Rig, UNIX_EPOCH_US};
use trikepilot::endpoint::{goes_to, StateFile};
use trikepilot::gcs::mav::*;
use trikepilot::gcs::signing::{key_from_passphrase, timestamp_from_unix_us, Signing, SigningKey};
use trikepilot::params::ParamStore;

/// A ground station: its link, its ids, its signer (a key, or none).
struct Gcs {
    link: usize,
    sysid: u8,
    compid: u8,
    signer: Signing,
}

/// The vehicle's signing clock (10 µs since 2015), as the ground station's
/// clock agrees with it.
fn clock(r: &Rig, epoch_us: u64) -> u64 {
    timestamp_from_unix_us(epoch_us + (r.t * 1e6) as u64)
}

fn gcs(r: &mut Rig, link: usize, compid: u8, key: Option<[u8; 32]>, epoch_us: u64) -> Gcs {
    if link != 0 {
        r.v.link_up(link, false);
    }
    let mut signer = Signing::new(None);
    if key.is_some() {
        let now = clock(r, epoch_us);
        signer.set_key(key, now, now);
    }
    Gcs {
        link,
        sysid: 255,
        compid,
        signer,
    }
}

fn send(r: &mut Rig, g: &mut Gcs, epoch_us: u64, msg: MavMessage) -> Vec<u8> {
    let now = clock(r, epoch_us);
    g.signer.tick(now);
    r.send_signed(g.link, g.sysid, g.compid, &mut g.signer, msg)
}

fn param_set_msg(value: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: "CRUISE_SPEED".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// The first message to `link` since `mark` satisfying `cond`, within
/// `timeout_s`.
fn seen_on(
    r: &mut Rig,
    link: usize,
    mark: usize,
    timeout_s: f64,
    cond: impl Fn(&MavMessage) -> bool,
) -> bool {
    let end = r.t + timeout_s;
    loop {
        if r.got[mark.min(r.got.len())..]
            .iter()
            .any(|s| goes_to(s.dest, link) && cond(&s.msg))
        {
            return true;
        }
        if r.t >= end {
            return false;
        }
        r.tick();
        r.complete(true);
    }
}

fn cruise_value(value: f32) -> impl Fn(&MavMessage) -> bool {
    move |m| {
        matches!(m, MavMessage::PARAM_VALUE(p)
            if param_name(p) == "CRUISE_SPEED" && (p.param_value - value).abs() < 1e-4)
    }
}

/// PARAM_SET CRUISE_SPEED from `g`: answered with the value within 1.5 s.
fn cruise_set(r: &mut Rig, g: &mut Gcs, epoch_us: u64, value: f32) -> bool {
    let m0 = r.mark();
    send(r, g, epoch_us, param_set_msg(value));
    seen_on(r, g.link, m0, 1.5, cruise_value(value))
}

/// SETUP_SIGNING from `g`; the STATUSTEXT about signing within 3 s.
fn setup_signing(r: &mut Rig, g: &mut Gcs, epoch_us: u64, key: [u8; 32]) -> Option<String> {
    let m0 = r.mark();
    let initial_timestamp = clock(r, epoch_us);
    send(
        r,
        g,
        epoch_us,
        MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
            initial_timestamp,
            target_system: 1,
            target_component: 1,
            secret_key: key,
        }),
    );
    r.text_since(m0, "Signing", 3.0).map(|t| text_of(&t))
}

fn key() -> [u8; 32] {
    key_from_passphrase("trikepilot test passphrase")
}

#[test]
fn signing_end_to_end() {
    let e = UNIX_EPOCH_US;
    let mut r = Rig::connected();
    r.disk_always_succeeds = true;
    let mut c = gcs(&mut r, 0, 190, None, e);
    assert!(
        cruise_set(&mut r, &mut c, e, 1.1),
        "unsigned PARAM_SET refused before signing is on"
    );
    let t = setup_signing(&mut r, &mut c, e, key());
    assert!(
        t.as_deref().is_some_and(|t| t.contains("Signing enabled")),
        "{t:?}"
    );
    // Unsigned: ignored.
    assert!(
        !cruise_set(&mut r, &mut c, e, 1.2),
        "unsigned PARAM_SET accepted with signing on"
    );
    // Wrong key: ignored.
    let mut w = gcs(&mut r, 1, 191, Some(key_from_passphrase("not the key")), e);
    assert!(
        !cruise_set(&mut r, &mut w, e, 1.3),
        "PARAM_SET with the wrong key accepted"
    );
    // Right key: accepted, and the vehicle's messages are signed.
    let mut g = gcs(&mut r, 2, 192, Some(key()), e);
    assert!(
        cruise_set(&mut r, &mut g, e, 1.4),
        "correctly signed PARAM_SET not accepted"
    );
    let m = r.mark();
    assert!(
        seen_on(&mut r, 2, m, 3.0, |m| matches!(m, MavMessage::HEARTBEAT(_))),
        "no HEARTBEAT"
    );
    let hb = r.got[m..]
        .iter()
        .find(|s| goes_to(s.dest, 2) && matches!(s.msg, MavMessage::HEARTBEAT(_)))
        .expect("HEARTBEAT");
    assert!(hb.signed, "vehicle heartbeat not signed");
    // Replay: the same signed bytes again are dropped.
    let m = r.mark();
    let old = send(&mut r, &mut g, e, param_set_msg(1.6));
    assert!(seen_on(&mut r, 2, m, 2.0, cruise_value(1.6)));
    assert!(cruise_set(&mut r, &mut g, e, 1.7));
    let m_replay = r.mark();
    r.send_raw(2, &old); // replayed
    r.run(0.5);
    assert!(
        !r.got[m_replay..].iter().any(|s| cruise_value(1.6)(&s.msg)),
        "replayed PARAM_SET was applied"
    );
    assert!(cruise_set(&mut r, &mut g, e, 1.7));
    // A trusted link takes unsigned messages.
    r.v.link_up(3, true);
    let mut tr = Gcs {
        link: 3,
        sysid: 255,
        compid: 193,
        signer: Signing::new(None),
    };
    assert!(
        cruise_set(&mut r, &mut tr, e, 1.8),
        "trusted link refused an unsigned PARAM_SET"
    );
    // The key persists across a restart: a vehicle booted a second later
    // with what the first wrote.
    let text = r
        .disk
        .get(&StateFile::Signing)
        .cloned()
        .flatten()
        .expect("the signing key written to disk");
    let stored = SigningKey::parse(&String::from_utf8(text).expect("text")).expect("a key file");
    let e2 = e + (r.t * 1e6) as u64 + 1_000_000;
    let mut r = Rig::booted_at(ParamStore::new(), 0.0, e2);
    r.v.set_signing(Some(stored));
    r.disk_always_succeeds = true;
    r.run(2.0);
    let mut c2 = gcs(&mut r, 0, 190, None, e2);
    assert!(
        !cruise_set(&mut r, &mut c2, e2, 1.9),
        "signing off after restart"
    );
    let mut g2 = gcs(&mut r, 1, 194, Some(key()), e2);
    assert!(cruise_set(&mut r, &mut g2, e2, 2.1));
    // Disabling: an all-zero key, sent signed (the answer comes unsigned).
    let t = setup_signing(&mut r, &mut g2, e2, [0; 32]);
    assert!(
        t.as_deref().is_some_and(|t| t.contains("Signing disabled")),
        "{t:?}"
    );
    let mut c3 = gcs(&mut r, 2, 195, None, e2);
    assert!(
        cruise_set(&mut r, &mut c3, e2, 2.2),
        "unsigned refused after disabling signing"
    );
}

#[test]
fn setup_signing_is_refused_while_armed() {
    let e = UNIX_EPOCH_US;
    let mut r = Rig::connected();
    r.disk_always_succeeds = true;
    let mut c = gcs(&mut r, 0, 190, None, e);
    let a = r
        .ack_within(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, &[1.0], 3.0)
        .expect("COMMAND_ACK");
    assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED);
    let t = setup_signing(&mut r, &mut c, e, key());
    assert!(t.as_deref().is_some_and(|t| t.contains("refused")), "{t:?}");
    assert!(
        cruise_set(&mut r, &mut c, e, 1.3),
        "signing was turned on while armed"
    );
}

#[test]
fn sysid_enforce_only_obeys_the_configured_gcs() {
    let e = UNIX_EPOCH_US;
    let mut r = Rig::connected();
    r.disk_always_succeeds = true;
    let mut c = gcs(&mut r, 0, 190, None, e); // system 255 = SYSID_MYGCS
    assert!(r.set_param("SYSID_ENFORCE", 1.0).is_some());
    let mut stranger = gcs(&mut r, 1, 190, None, e);
    stranger.sysid = 77;
    assert!(
        !cruise_set(&mut r, &mut stranger, e, 1.2),
        "a stranger's PARAM_SET was obeyed"
    );
    let m0 = r.mark();
    send(
        &mut r,
        &mut stranger,
        e,
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            param2: 21196.0,
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    );
    assert!(
        !seen_on(&mut r, 1, m0, 1.5, |m| matches!(
            m,
            MavMessage::COMMAND_ACK(_)
        )),
        "a stranger's command was answered"
    );
    let m = r.mark();
    let hb = r.heartbeat_since(m, 2.0, |_| true).expect("HEARTBEAT");
    assert!(
        !hb.base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
        "a stranger armed the vehicle"
    );
    // Reading stays open to anyone.
    let m1 = r.mark();
    send(
        &mut r,
        &mut stranger,
        e,
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: "CRUISE_SPEED".into(),
        }),
    );
    assert!(seen_on(&mut r, 1, m1, 2.0, |m| matches!(
        m,
        MavMessage::PARAM_VALUE(_)
    )));
    assert!(
        cruise_set(&mut r, &mut c, e, 1.4),
        "the configured GCS was refused"
    );
}
