//! MAVLink protocols as sans-IO state machines.

pub mod budget;
pub mod command;
pub mod frame;
pub mod gnss_inject;
pub mod gps_input;
pub mod guided;
pub mod link;
pub mod mission;
pub mod params;
pub mod server;
pub mod signing;
pub mod telemetry;
pub mod texts;
pub mod undecoded;

/// The MAVLink dialect used everywhere (ardupilotmega includes common).
pub use mavlink::dialects::ardupilotmega as mav;
pub mod streams;

#[cfg(test)]
mod tests {
    /// The services do not know the server (it holds and calls them), so
    /// the MAVLink layer has no import circle.
    #[test]
    fn services_do_not_reach_into_the_server() {
        let services = [
            ("command.rs", include_str!("command.rs")),
            ("gnss_inject.rs", include_str!("gnss_inject.rs")),
            ("gps_input.rs", include_str!("gps_input.rs")),
            ("guided.rs", include_str!("guided.rs")),
            ("link.rs", include_str!("link.rs")),
            ("mission.rs", include_str!("mission.rs")),
            ("params.rs", include_str!("params.rs")),
            ("streams.rs", include_str!("streams.rs")),
            ("undecoded.rs", include_str!("undecoded.rs")),
        ];
        for (name, text) in services {
            let code = text.split("#[cfg(test)]").next().unwrap_or_default();
            for (n, line) in code.lines().enumerate() {
                let line = line.split("//").next().unwrap_or_default();
                assert!(
                    !line.contains("server::") && !line.contains("GcsServer"),
                    "gcs/{name}:{}: {line}",
                    n + 1
                );
            }
        }
    }
}
