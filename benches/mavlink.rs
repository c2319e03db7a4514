//! MAVLink: frame parsing and encoding throughput, and the vehicle side of
//! the mission and parameter protocols, in memory (no sockets): the figures
//! are what the GCS server itself costs per message.
//!
//!     cargo bench --bench mavlink

mod common;

use common::{Vehicle, GCS_COMP, GCS_SYS};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use mavlink::Message;
use num_traits::FromPrimitive;
use std::hint::black_box;
use std::time::Duration;
use trikepilot::gcs::frame::{encode, Frame, FrameParser};
use trikepilot::gcs::mav::*;
use trikepilot::gcs::server::Outgoing;
use trikepilot::mission::MissionItem;
use trikepilot::params::P;

fn gcs_header(seq: u8) -> mavlink::MavHeader {
    mavlink::MavHeader {
        system_id: GCS_SYS.into(),
        component_id: GCS_COMP,
        sequence: seq,
    }
}

fn telemetry_messages() -> Vec<MavMessage> {
    vec![
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 10,
            mavtype: MavType::MAV_TYPE_GROUND_ROVER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }),
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: 123_456,
            roll: 0.01,
            pitch: -0.02,
            yaw: 1.2,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: 0.3,
        }),
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: 123_456,
            lat: 223_190_000,
            lon: 873_091_000,
            alt: 40_000,
            relative_alt: 0,
            vx: 120,
            vy: -30,
            vz: 0,
            hdg: 9_000,
        }),
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: 0.0,
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            x: 223_190_000,
            y: 873_091_000,
            z: 0.0,
            seq: 7,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            current: 0,
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }),
    ]
}

fn frames(c: &mut Criterion) {
    let msgs = telemetry_messages();
    let mut stream = Vec::new();
    let mut n_frames = 0u64;
    for k in 0..250u32 {
        for m in &msgs {
            stream.extend(encode(gcs_header(k as u8), m));
            n_frames += 1;
        }
    }
    let mut g = c.benchmark_group("mavlink_parse");
    g.throughput(Throughput::Bytes(stream.len() as u64));
    g.bench_function(format!("parse_{n_frames}_frames"), |b| {
        let mut parser = FrameParser::new();
        let mut out: Vec<Frame> = Vec::with_capacity(n_frames as usize);
        b.iter(|| {
            out.clear();
            parser.push(black_box(&stream), &mut out);
            assert_eq!(out.len() as u64, n_frames);
        })
    });
    g.throughput(Throughput::Elements(n_frames));
    g.bench_function(format!("parse_and_decode_{n_frames}_frames"), |b| {
        let mut parser = FrameParser::new();
        let mut out: Vec<Frame> = Vec::with_capacity(n_frames as usize);
        b.iter(|| {
            out.clear();
            parser.push(black_box(&stream), &mut out);
            for f in &out {
                black_box(f.decode());
            }
        })
    });
    g.finish();

    let mut g = c.benchmark_group("mavlink_encode");
    for m in &msgs {
        g.throughput(Throughput::Elements(1));
        g.bench_function(m.message_name(), |b| {
            b.iter(|| black_box(encode(gcs_header(0), black_box(m))))
        });
    }
    g.finish();
}

/// MISSION_COUNT, then every MISSION_ITEM_INT the vehicle asks for, to the ACK.
fn upload(v: &mut Vehicle, items: &[MissionItem]) {
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    v.out.clear();
    v.deliver(&encode(gcs_header(0), &count));
    for (seq, it) in items.iter().enumerate() {
        let m = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: it.params[0],
            param2: it.params[1],
            param3: it.params[2],
            param4: it.params[3],
            x: it.x,
            y: it.y,
            z: it.z,
            seq: seq as u16,
            command: MavCmd::from_u16(it.command).unwrap_or_default(),
            target_system: 1,
            target_component: 1,
            frame: MavFrame::from_u8(it.frame).unwrap_or_default(),
            current: 0,
            autocontinue: it.autocontinue as u8,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        v.out.clear();
        v.deliver(&encode(gcs_header(seq as u8), &m));
    }
    assert!(last_is(&v.out, 47), "upload ends with MISSION_ACK");
}

/// MISSION_REQUEST_LIST, then MISSION_REQUEST_INT for each item, then the ACK.
fn download(v: &mut Vehicle, n: usize) {
    let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    });
    v.out.clear();
    v.deliver(&encode(gcs_header(0), &list));
    for seq in 0..n {
        let m = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: seq as u16,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        v.out.clear();
        v.deliver(&encode(gcs_header(seq as u8), &m));
        assert!(last_is(&v.out, 73), "MISSION_ITEM_INT {seq}");
    }
    let ack = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 1,
        target_component: 1,
        mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    v.deliver(&encode(gcs_header(0), &ack));
}

fn last_is(out: &[Outgoing], msgid: u32) -> bool {
    out.last().is_some_and(|o| {
        let b = &o.bytes;
        b.len() > 9 && (b[7] as u32 | (b[8] as u32) << 8 | (b[9] as u32) << 16) == msgid
    })
}

fn grid(n: usize) -> Vec<MissionItem> {
    let mut items = vec![MissionItem::waypoint(22.319, 87.3091)];
    for k in 1..n {
        let row = (k / 50) as f64;
        let col = (k % 50) as f64;
        items.push(MissionItem::waypoint(
            22.319 + row * 1e-5,
            87.3091 + col * 1e-5,
        ));
    }
    items
}

fn mission_protocol(c: &mut Criterion) {
    let mut g = c.benchmark_group("mission_protocol");
    for n in [100usize, 500, 10_000] {
        let items = grid(n);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("upload_{n}"), |b| {
            b.iter_batched_ref(Vehicle::new, |v| upload(v, &items), BatchSize::PerIteration)
        });
        g.bench_function(format!("download_{n}"), |b| {
            b.iter_batched_ref(
                || {
                    let mut v = Vehicle::new();
                    upload(&mut v, &items);
                    v
                },
                |v| download(v, n),
                BatchSize::PerIteration,
            )
        });
    }
    g.finish();
}

fn params(c: &mut Criterion) {
    let mut g = c.benchmark_group("param_protocol");
    let list = encode(
        gcs_header(0),
        &MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        }),
    );
    let n = trikepilot::params::table::TABLE.len();
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function(format!("request_list_{n}"), |b| {
        let mut v = Vehicle::new();
        b.iter(|| {
            v.out.clear();
            v.deliver(&list);
            assert_eq!(v.out.len(), n);
        })
    });
    g.throughput(Throughput::Elements(1));
    let mut k = 0u32;
    g.bench_function("param_set", |b| {
        let mut v = Vehicle::new();
        b.iter(|| {
            k += 1;
            let m = MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: 1.0 + (k % 2) as f32 * 0.5,
                target_system: 1,
                target_component: 1,
                param_id: "CRUISE_SPEED".into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            });
            v.out.clear();
            v.deliver(&encode(gcs_header(0), &m));
            assert!(last_is(&v.out, 22));
        })
    });
    g.finish();
    let _ = P::CRUISE_SPEED;
}

fn telemetry_tick(c: &mut Criterion) {
    // One GCS tick (heartbeat, streams, mission current) at 20 Hz.
    let mut g = c.benchmark_group("gcs_tick");
    g.throughput(Throughput::Elements(1));
    g.bench_function("tick_default_streams", |b| {
        let mut v = Vehicle::new();
        let mut t = 0.05;
        b.iter(|| {
            t += 0.05;
            v.out.clear();
            v.gcs.tick(t, &mut v.ap, &mut v.out);
            black_box(v.out.len());
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1)).sample_size(20);
    targets = frames, mission_protocol, params, telemetry_tick
}
criterion_main!(benches);
