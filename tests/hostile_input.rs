//! Property tests: whatever arrives from outside — bytes on a MAVLink link,
//! CRC-valid frames with arbitrary payloads, parameter files, mission files,
//! QGroundControl plans — is refused or handled, never a panic, and leaves
//! the vehicle in a sane state (finite outputs, parameters in range).

use mavlink::Message;
use proptest::prelude::*;
use trikepilot::gcs::frame::{Frame, FrameParser};
use trikepilot::gcs::mav::MavMessage;
use trikepilot::gcs::server::GcsServer;
use trikepilot::navigation::geo::GeoPoint;
use trikepilot::params::{ParamStore, TABLE};
use trikepilot::sim::{RoverSim, SimConfig};
use trikepilot::vehicle::Autopilot;

/// Message ids a ground station sends (and some it should not).
const IDS: &[u32] = &[
    0, 11, 20, 21, 23, 39, 40, 41, 43, 44, 45, 47, 51, 69, 70, 73, 75, 76, 84, 86, 110, 111, 166,
    256, 300,
];

/// A CRC-valid MAVLink 2 frame with the given id and payload bytes.
fn frame_bytes(msgid: u32, sys: u8, comp: u8, seq: u8, payload: &[u8]) -> Vec<u8> {
    let len = payload.len().min(255);
    let mut f = vec![
        0xFD,
        len as u8,
        0,
        0,
        seq,
        sys,
        comp,
        msgid as u8,
        (msgid >> 8) as u8,
        (msgid >> 16) as u8,
    ];
    f.extend_from_slice(&payload[..len]);
    let extra = MavMessage::extra_crc(msgid);
    let crc = mavlink::calculate_crc(&f[1..], extra);
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

struct Vehicle {
    gcs: GcsServer,
    ap: Autopilot,
    sim: RoverSim,
    t: f64,
}

impl Vehicle {
    fn new() -> Self {
        let params = ParamStore::new();
        let sim = RoverSim::new(SimConfig::from_params(&params)).expect("sim");
        Vehicle {
            gcs: GcsServer::new(1_700_000_000_000_000),
            ap: Autopilot::new(params, GeoPoint::new(22.319, 87.3091, 40.0), 0.0),
            sim,
            t: 0.0,
        }
    }

    fn feed(&mut self, frames: &[Frame]) {
        let mut out = Vec::new();
        let mut effects = Vec::new();
        for f in frames {
            self.gcs
                .dispatch(self.t, 0, f, 1, &mut self.ap, &mut out, &mut effects);
        }
        // A few ticks of the loop and telemetry.
        let mut act = trikepilot::sim::Actuation::default();
        for _ in 0..4 {
            let s = self.sim.step(&act, 0.05);
            self.t += 0.05;
            act = self.ap.step(self.t, Some(&s));
            self.gcs.tick(self.t, &mut self.ap, &mut out);
            assert!(
                act.duty.is_finite() && act.duty.abs() <= 1.0,
                "duty {}",
                act.duty
            );
            assert!(
                act.steer_cmd.is_finite() && act.steer_cmd.abs() <= 1.0,
                "steer {}",
                act.steer_cmd
            );
        }
        for (i, def) in TABLE.iter().enumerate() {
            let v = self.ap.params().values()[i];
            assert!(
                v.is_finite() && v >= def.min && v <= def.max,
                "{} = {v}",
                def.name
            );
        }
        assert!(self.ap.mission().len() <= trikepilot::mission::MAX_ITEMS);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_on_a_link(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let mut p = FrameParser::new();
        let mut frames = Vec::new();
        p.push(&bytes, &mut frames);
        let mut v = Vehicle::new();
        v.feed(&frames);
    }

    #[test]
    fn crc_valid_frames_with_arbitrary_payloads(
        msgs in proptest::collection::vec(
            (proptest::sample::select(IDS), any::<u8>(), proptest::collection::vec(any::<u8>(), 0..80)),
            1..40,
        )
    ) {
        let mut stream = Vec::new();
        for (i, (id, sys, payload)) in msgs.iter().enumerate() {
            // Mostly addressed to us (target system 1 is the first payload byte in many messages).
            stream.extend(frame_bytes(*id, *sys, 190, i as u8, payload));
        }
        let mut p = FrameParser::new();
        let mut frames = Vec::new();
        p.push(&stream, &mut frames);
        prop_assert_eq!(frames.len(), msgs.len());
        let mut v = Vehicle::new();
        v.feed(&frames);
    }

    #[test]
    fn absurd_values_in_known_messages(
        p in proptest::array::uniform7(prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), Just(f32::MAX), Just(-1e30f32), any::<f32>()]),
        cmd in proptest::sample::select(&[16u16, 20, 176, 178, 179, 192, 224, 300, 400, 511, 512, 246, 520, 21, 22])
    ) {
        let mut payload = Vec::new();
        for x in p { payload.extend_from_slice(&x.to_le_bytes()); }
        payload.extend_from_slice(&cmd.to_le_bytes());
        payload.extend_from_slice(&[1, 1, 0]); // target system, component, confirmation
        let mut v = Vehicle::new();
        let mut parser = FrameParser::new();
        let mut frames = Vec::new();
        parser.push(&frame_bytes(76, 255, 190, 0, &payload), &mut frames); // COMMAND_LONG
        // PARAM_SET of every parameter to the same absurd value.
        for def in TABLE.iter().take(80) {
            let mut ps = p[0].to_le_bytes().to_vec();
            ps.extend_from_slice(&[1, 1]);
            let mut name = [0u8; 16];
            name[..def.name.len()].copy_from_slice(def.name.as_bytes());
            ps.extend_from_slice(&name);
            ps.push(9);
            parser.push(&frame_bytes(23, 255, 190, 1, &ps), &mut frames);
        }
        v.feed(&frames);
    }

    #[test]
    fn parameter_files_never_panic(text in "\\PC{0,400}") {
        let _ = trikepilot::params::file::parse(&text, false);
        let mut s = ParamStore::new();
        let _ = s.apply_text(&text);
    }

    #[test]
    fn mission_files_never_panic(lines in proptest::collection::vec("[-0-9.eE\\t a-z]{0,80}", 0..20)) {
        let text = format!("QGC WPL 110\n{}", lines.join("\n"));
        if let Ok(items) = trikepilot::mission::wpl::parse(&text) {
            // What parses, validates: render and parse again gives the same items.
            let again = trikepilot::mission::wpl::parse(&trikepilot::mission::wpl::render(&items, 0));
            prop_assert_eq!(again.ok(), Some(items));
        }
    }

    #[test]
    fn plan_files_never_panic(text in "\\PC{0,300}") {
        let _ = trikepilot::mission::plan::parse(&text);
        let json = format!("{{\"fileType\":\"Plan\",\"mission\":{{\"items\":[{text}]}}}}");
        let _ = trikepilot::mission::plan::parse(&json);
    }
}

/// The parser keeps its memory bounded whatever it is fed.
#[test]
fn parser_memory_is_bounded_under_a_flood_of_garbage() {
    let mut p = FrameParser::new();
    let mut out = Vec::new();
    let mut x: u32 = 12345;
    for _ in 0..2000 {
        let chunk: Vec<u8> = (0..1024)
            .map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                (x >> 16) as u8
            })
            .collect();
        p.push(&chunk, &mut out);
        out.clear();
        assert!(
            p.buffered() <= 2 * 280,
            "parser holds {} bytes",
            p.buffered()
        );
    }
}

/// Frames one message's worth of bytes.
fn parse_all(bytes: &[u8]) -> Vec<Frame> {
    let mut p = FrameParser::new();
    let mut out = Vec::new();
    p.push(bytes, &mut out);
    out
}

/// The vehicle's answers to `frames` (sent from system 255, component 190).
fn answers(v: &mut Vehicle, frames: &[Vec<u8>]) -> Vec<Frame> {
    let mut out = Vec::new();
    let mut effects = Vec::new();
    for bytes in frames {
        for f in parse_all(bytes) {
            v.gcs
                .dispatch(v.t, 0, &f, 1, &mut v.ap, &mut out, &mut effects);
        }
    }
    out.iter().flat_map(|o| parse_all(&o.bytes)).collect()
}

/// COMMAND_LONG payload: params 1–7, command, target system / component.
fn command_long(command: u16, target: (u8, u8)) -> Vec<u8> {
    let mut p = vec![0u8; 28];
    p.extend_from_slice(&command.to_le_bytes());
    p.extend_from_slice(&[target.0, target.1, 0]);
    p
}

/// COMMAND_INT payload: params 1–4, x, y, z, command, target, frame.
fn command_int(command: u16, target: (u8, u8), frame: u8) -> Vec<u8> {
    let mut p = vec![0u8; 28];
    p.extend_from_slice(&command.to_le_bytes());
    p.extend_from_slice(&[target.0, target.1, frame, 0, 0]);
    p
}

/// (command id, result) of every COMMAND_ACK, read from the raw payload.
fn command_acks(frames: &[Frame]) -> Vec<(u16, u8)> {
    frames
        .iter()
        .filter(|f| f.msgid == 77)
        .map(|f| {
            let p = f.payload();
            let b = |i: usize| p.get(i).copied().unwrap_or(0);
            (u16::from_le_bytes([b(0), b(1)]), b(2))
        })
        .collect()
}

const UNSUPPORTED: u8 = 3; // MAV_RESULT_UNSUPPORTED

#[test]
fn a_command_outside_the_dialect_gets_exactly_one_unsupported_ack() {
    let mut v = Vehicle::new();
    let long = frame_bytes(76, 255, 190, 1, &command_long(12345, (1, 1)));
    assert_eq!(
        command_acks(&answers(&mut v, &[long])),
        vec![(12345, UNSUPPORTED)]
    );
    let int = frame_bytes(75, 255, 190, 2, &command_int(12345, (1, 0), 6));
    assert_eq!(
        command_acks(&answers(&mut v, &[int])),
        vec![(12345, UNSUPPORTED)]
    );
    // A known command (MAV_CMD_COMPONENT_ARM_DISARM) in a frame outside the
    // dialect: the command cannot be understood either.
    let int = frame_bytes(75, 255, 190, 3, &command_int(400, (1, 1), 200));
    assert_eq!(
        command_acks(&answers(&mut v, &[int])),
        vec![(400, UNSUPPORTED)]
    );
    assert!(!v.ap.armed());
    // Addressed to another system: forwarded, not answered.
    let other = frame_bytes(76, 255, 190, 4, &command_long(12345, (7, 1)));
    assert_eq!(command_acks(&answers(&mut v, &[other])), vec![]);
}

#[test]
fn a_mission_item_in_a_frame_outside_the_dialect_is_refused_as_unsupported_frame() {
    let mut v = Vehicle::new();
    // MISSION_COUNT: count 2, target 1/1, mission type 0.
    let count = frame_bytes(44, 255, 190, 1, &[2, 0, 1, 1, 0]);
    let requests = answers(&mut v, &[count]);
    assert!(
        requests.iter().any(|f| f.msgid == 51),
        "no MISSION_REQUEST_INT"
    );
    // MISSION_ITEM_INT `seq`, NAV_WAYPOINT, in `frame`.
    let item = |seq: u16, frame: u8| {
        let mut p = vec![0u8; 16];
        p.extend_from_slice(&223_190_000i32.to_le_bytes());
        p.extend_from_slice(&873_091_000i32.to_le_bytes());
        p.extend_from_slice(&0f32.to_le_bytes());
        p.extend_from_slice(&seq.to_le_bytes());
        p.extend_from_slice(&16u16.to_le_bytes());
        p.extend_from_slice(&[1, 1, frame, 0, 1, 0]);
        frame_bytes(73, 255, 190, 2 + seq as u8, &p)
    };
    // Item 0 is home, then the waypoint in an unknown frame.
    let acks: Vec<u8> = answers(&mut v, &[item(0, 6), item(1, 200)])
        .iter()
        .filter(|f| f.msgid == 47)
        .map(|f| f.payload().get(2).copied().unwrap_or(0))
        .collect();
    // MAV_MISSION_UNSUPPORTED_FRAME = 2.
    assert_eq!(acks, vec![2]);
}

#[cfg(unix)]
#[test]
fn state_files_that_are_not_regular_files_never_block_nor_fail_open() {
    use trikepilot::app::service::{load_mission, load_signing, MISSION_FILE, SIGNING_FILE};
    let dir = tempfile::tempdir().expect("tempdir");
    // A dangling signing key link refuses to start (it must not read as
    // "no key", which would start the vehicle unsigned).
    std::os::unix::fs::symlink(dir.path().join("gone"), dir.path().join(SIGNING_FILE))
        .expect("symlink");
    assert!(load_signing(dir.path()).is_err());
    std::fs::remove_file(dir.path().join(SIGNING_FILE)).expect("rm");
    // A link to /dev/zero: refused at once, not read forever.
    std::os::unix::fs::symlink("/dev/zero", dir.path().join(SIGNING_FILE)).expect("symlink");
    assert!(load_signing(dir.path()).is_err());
    // A FIFO as the stored mission: start-up does not wait for a writer.
    let fifo = std::ffi::CString::new(dir.path().join(MISSION_FILE).to_str().expect("utf-8 path"))
        .expect("path");
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(fifo.as_ptr(), 0o600) }, 0);
    assert_eq!(load_mission(dir.path()), None);
}

#[test]
fn a_parameter_file_of_bad_lines_costs_a_bounded_number_of_errors() {
    // 200,000 bad lines, as a user file and as the stored state: a few
    // errors (each one a log line at start-up), not one per line.
    let text = "NO_SUCH_PARAM 1\n".repeat(200_000);
    let (entries, errors) = trikepilot::params::file::parse(&text, false);
    assert!(entries.is_empty());
    assert!(errors.len() <= 25, "{} errors", errors.len());
    let (_, warnings) = ParamStore::from_state_text(&text);
    assert!(warnings.len() <= 25, "{} warnings", warnings.len());
    let mut store = ParamStore::new();
    assert!(store.apply_text(&text).len() <= 25);
}

#[test]
fn a_parameter_given_twice_in_a_file_is_an_error_naming_both_lines() {
    let mut store = ParamStore::new();
    let errors = store.apply_text("VEL_KP 1\n# a comment\nVEL_KP 2\n");
    assert_eq!(errors.len(), 1, "{errors:?}");
    let e = errors[0].to_string();
    assert!(
        e.contains("line 3") && e.contains("line 1") && e.contains("VEL_KP"),
        "{e}"
    );
}

// --- fence lists from anywhere ------------------------------------------------

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        -1000.0f32..1000.0,
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(0.0),
        Just(3.0),
        Just(4.0),
    ]
}

fn fence_item() -> impl Strategy<Value = trikepilot::mission::MissionItem> {
    (
        prop_oneof![5000u16..=5004, Just(5100u16), Just(16u16), any::<u16>()],
        any_f32(),
        // Near home mostly, sometimes anywhere (or off the globe).
        prop_oneof![223_180_000i32..223_200_000, any::<i32>()],
        prop_oneof![873_080_000i32..873_100_000, any::<i32>()],
        any_f32(),
    )
        .prop_map(|(command, p1, x, y, z)| trikepilot::mission::MissionItem {
            command,
            frame: 0,
            params: [p1, 0.0, 0.0, 0.0],
            x,
            y,
            z,
            autocontinue: true,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Whatever a ground station uploads as a fence or rally list, checking
    /// it, measuring against it and routing round it never panics.
    #[test]
    fn fence_lists_never_panic(items in proptest::collection::vec(fence_item(), 0..24),
                               px in -80.0f64..80.0, py in -80.0f64..80.0) {
        use trikepilot::mission::fence::{rally_points, Fence};
        use trikepilot::navigation::geo::LocalFrame;
        let _ = rally_points(&items);
        let home = trikepilot::navigation::geo::GeoPoint::new(22.319, 87.3091, 40.0);
        if let Ok(f) = Fence::from_items(items, &LocalFrame::new(home)) {
            let _ = f.room((px, py));
            let _ = f.segment_room((0.0, 0.0), (px, py));
            let e = trikepilot::vehicle::geofence::Enforced::zones_only(&f);
            let _ = trikepilot::vehicle::route::plan(&e, (0.0, 0.0), (px, py), 2.0);
            for z in &f.zones {
                if let trikepilot::navigation::fence::Shape::Polygon(p) = &z.shape {
                    let _ = p.inflate(2.0);
                    let _ = p.inflate(-2.0);
                }
            }
        }
    }

    /// Polygons from arbitrary vertices: refused or usable, never a panic.
    #[test]
    fn polygons_never_panic(v in proptest::collection::vec((-1e3f64..1e3, -1e3f64..1e3), 0..12),
                            m in -5.0f64..5.0) {
        if let Ok(p) = trikepilot::navigation::fence::Polygon::new(v) {
            let _ = p.contains((0.0, 0.0));
            let _ = p.inflate(m);
            prop_assert!(p.area_m2() > 0.0);
        }
    }
}
